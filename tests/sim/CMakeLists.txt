hamilton_add_test(test_sim_simulate test_simulate.cpp LIBS hamilton::sim)
hamilton_add_test(test_sim_write_simulation test_write_simulation.cpp LIBS hamilton::sim)
hamilton_add_test(test_sim_calibration test_sim_calibration.cpp LIBS hamilton::sim nlohmann_json::nlohmann_json)
hamilton_add_test(test_sim_attitude_output test_sim_attitude_output.cpp LIBS hamilton::sim)
