find_package(CLI11 CONFIG REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
# The program's own building blocks (the estimation pipeline, progress), shared with the tests and
# the accuracy benchmark so that they run exactly what the program runs. Not installed.
add_library(hamilton_app STATIC pipeline.cpp pipeline_batch.cpp progress.cpp plots.cpp report.cpp)
target_include_directories(hamilton_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hamilton_app PUBLIC hamilton::hamilton PRIVATE hamilton_batch fmt::fmt hamilton_warnings)
add_executable(hamilton_cli main.cpp demo.cpp estimate.cpp point.cpp evaluate.cpp simulate.cpp)
set_target_properties(hamilton_cli PROPERTIES OUTPUT_NAME hamilton)
target_link_libraries(hamilton_cli PRIVATE hamilton_app CLI11::CLI11 fmt::fmt nlohmann_json::nlohmann_json hamilton_warnings)
install(TARGETS hamilton_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
