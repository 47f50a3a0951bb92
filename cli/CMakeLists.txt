find_package(CLI11 CONFIG REQUIRED)
add_executable(hamilton_cli main.cpp demo.cpp estimate.cpp point.cpp evaluate.cpp simulate.cpp import.cpp)
set_target_properties(hamilton_cli PROPERTIES OUTPUT_NAME hamilton)
target_link_libraries(hamilton_cli PRIVATE hamilton::app CLI11::CLI11 fmt::fmt nlohmann_json::nlohmann_json
                      hamilton_warnings)
install(TARGETS hamilton_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
