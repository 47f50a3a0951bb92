find_package(FastFloat REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(fmt REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ERFA REQUIRED IMPORTED_TARGET GLOBAL erfa)

add_library(hamilton_datasets STATIC
  src/csv.cpp
  src/atomic_file.cpp
  src/dataset.cpp
  src/json_lines.cpp
  src/catalog.cpp
  src/earth_frames.cpp
  src/aem.cpp
  src/simulate.cpp
  src/simulate_scenario.cpp
  src/evaluate.cpp
)
add_library(hamilton::datasets ALIAS hamilton_datasets)
set_target_properties(hamilton_datasets PROPERTIES EXPORT_NAME datasets OUTPUT_NAME hamilton_datasets
                      POSITION_INDEPENDENT_CODE ON)
target_include_directories(hamilton_datasets PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(hamilton_datasets
  PUBLIC hamilton::estimation
  PRIVATE FastFloat::fast_float nlohmann_json::nlohmann_json fmt::fmt PkgConfig::ERFA
          $<BUILD_INTERFACE:hamilton_warnings>)
# Where the set-up puts the star catalog; overridable at run time with HAMILTON_CATALOG.
target_compile_definitions(hamilton_datasets PRIVATE
  HAMILTON_DEFAULT_CATALOG="${PROJECT_SOURCE_DIR}/data/catalog/stars.dat")
