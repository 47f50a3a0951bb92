hamilton_add_test(test_sky_catalog test_catalog.cpp LIBS hamilton::sky)
hamilton_add_test(test_sky_earth_frames test_earth_frames.cpp LIBS hamilton::sky)
