add_library(hamilton_estimation STATIC
  src/models.cpp
  src/mekf.cpp
  src/mekf_propagation.cpp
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

# The Ceres batch solver (hamilton::batch): its own library so that only it, its tests and its
# benchmarks compile against Ceres, and so that the fuzz stage (which needs no Ceres) can skip it.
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
add_library(hamilton::batch ALIAS hamilton_batch)
set_target_properties(hamilton_batch PROPERTIES EXPORT_NAME batch OUTPUT_NAME hamilton_batch
                      POSITION_INDEPENDENT_CODE ON)
target_link_libraries(hamilton_batch PUBLIC hamilton_estimation Ceres::ceres PRIVATE $<BUILD_INTERFACE:hamilton_warnings>)
endif()
