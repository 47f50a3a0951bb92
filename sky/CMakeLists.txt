# hamilton::sky: the star catalog and astrometry, time scales (UTC, TAI, TT, UT1) and the Earth
# frames (ERFA).
hamilton_add_library(sky
  SOURCES src/catalog.cpp src/earth_frames.cpp
  PUBLIC hamilton::core
  PRIVATE FastFloat::fast_float fmt::fmt PkgConfig::ERFA $<BUILD_INTERFACE:hamilton::internal>)
# Where the set-up puts the star catalog; overridable at run time with HAMILTON_CATALOG.
target_compile_definitions(hamilton_sky PRIVATE
  HAMILTON_DEFAULT_CATALOG="${PROJECT_SOURCE_DIR}/data/catalog/stars.dat")
