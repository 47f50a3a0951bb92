# Installs hamilton into a temporary prefix, then configures, builds and runs a separate consumer
# project against it with find_package(hamilton CONFIG REQUIRED).
get_target_property(hamilton_consumer_eigen_includes Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
add_test(NAME package.installed_consumer
         COMMAND ${CMAKE_COMMAND}
                 -DHAMILTON_BUILD_DIR=${CMAKE_BINARY_DIR}
                 -DCONSUMER_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/project
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work
                 -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
                 -DSANITIZE=${HAMILTON_SANITIZE}
                 "-DEIGEN_INCLUDE_DIRS=${hamilton_consumer_eigen_includes}"
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
set_tests_properties(package.installed_consumer PROPERTIES TIMEOUT 600)
add_test(NAME package.readme_example_is_compiled
         COMMAND ${CMAKE_COMMAND} -DREADME=${PROJECT_SOURCE_DIR}/README.md
                 -DEXAMPLE=${CMAKE_CURRENT_SOURCE_DIR}/project/estimate_example.cpp
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/readme_example.cmake)
