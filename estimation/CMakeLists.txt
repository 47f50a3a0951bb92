add_library(hamilton_estimation STATIC
  src/models.cpp
  src/mekf.cpp
  src/smoother.cpp
  src/wahba.cpp
)
add_library(hamilton::estimation ALIAS hamilton_estimation)
set_target_properties(hamilton_estimation PROPERTIES EXPORT_NAME estimation OUTPUT_NAME hamilton_estimation
                      POSITION_INDEPENDENT_CODE ON)
target_include_directories(hamilton_estimation PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(hamilton_estimation PUBLIC hamilton::core PRIVATE $<BUILD_INTERFACE:hamilton_warnings>)

# The Ceres batch solver's building blocks (in progress). Kept in their own internal library so
# that only the batch solver, its tests and benchmarks compile and link against Ceres; it joins
# hamilton::estimation when the solver is complete.
if(NOT HAMILTON_FUZZ)
find_package(Ceres 2.1 REQUIRED)
add_library(hamilton_batch STATIC
  src/batch/manifold.cpp
  src/batch/preintegration.cpp
  src/batch/residuals.cpp
  src/batch/banded_covariance.cpp
  src/batch/solver.cpp
  src/batch/solver_window.cpp
)
set_target_properties(hamilton_batch PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(hamilton_batch PUBLIC hamilton_estimation Ceres::ceres PRIVATE hamilton_warnings)
endif()
