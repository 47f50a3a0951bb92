cmake_minimum_required(VERSION 3.25)
project(hamilton_consumer LANGUAGES CXX)
find_package(hamilton 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE hamilton::hamilton)
add_executable(estimate_example estimate_example.cpp)   # the README's example
target_link_libraries(estimate_example PRIVATE hamilton::hamilton)
