# hamilton::sim: the sensor simulator and its scenarios (built-in and JSON).
hamilton_add_library(sim
  SOURCES src/faults.cpp src/simulate.cpp src/simulate_scenario.cpp
  PUBLIC hamilton::io hamilton::sky hamilton::estimation
  PRIVATE nlohmann_json::nlohmann_json fmt::fmt PkgConfig::ERFA $<BUILD_INTERFACE:hamilton::internal>)
