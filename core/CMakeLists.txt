hamilton_add_library(core
  SOURCES src/rotation.cpp src/euler.cpp src/kinematics.cpp src/pointing.cpp
  PUBLIC Eigen3::Eigen)
