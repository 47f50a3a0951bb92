cmake_minimum_required(VERSION 3.25)
project(hamilton VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Spacecraft attitude estimation: quaternion core, MEKF/RTS, Ceres batch solver")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(HAMILTON_BUILD_TESTS "Build the test suite" ${PROJECT_IS_TOP_LEVEL})
option(HAMILTON_BUILD_BENCH "Build the Google Benchmark programs" ${PROJECT_IS_TOP_LEVEL})
option(HAMILTON_BUILD_CLI "Build the hamilton program" ON)
option(HAMILTON_WERROR "Treat warnings in hamilton's own code as errors" OFF)
option(HAMILTON_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(HAMILTON_FUZZ "Build only the libFuzzer targets (requires clang)" OFF)
option(HAMILTON_NATIVE "Compile hamilton's own code for this machine's CPU (-march=native): faster, not portable" OFF)

find_program(HAMILTON_CCACHE ccache)
if(HAMILTON_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${HAMILTON_CCACHE}")
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bin")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# Warnings for hamilton's own code only; linked PRIVATE so it never reaches consumers.
add_library(hamilton_warnings INTERFACE)
target_compile_options(hamilton_warnings INTERFACE -Wall -Wextra -Wpedantic
                       $<$<BOOL:${HAMILTON_WERROR}>:-Werror>)
if(HAMILTON_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "HAMILTON_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  set(HAMILTON_BUILD_TESTS OFF)
  set(HAMILTON_BUILD_BENCH OFF)
  set(HAMILTON_BUILD_CLI OFF)
endif()
if(HAMILTON_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  # Under ASan, Eigen stops trusting glibc's 16-byte malloc alignment (Memory.h tests
  # __SANITIZE_ADDRESS__) and switches to its own aligned allocator, while the prebuilt libceres
  # uses plain malloc: a dynamic Eigen object allocated on one side and freed on the other then
  # corrupts the heap. glibc on LP64 does align to 16 bytes, so keep Eigen's normal choice.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

# -march=native for every target of this build (libraries, program, tests, benchmarks), as a
# directory option: it is not a usage requirement of the exported targets. Eigen's alignment is
# pinned to the portable build's 16 bytes (-march=native with AVX would make it 32), so that the
# layout of every Eigen member of a public struct (Matrix6d in BatchEpoch, …) and Eigen's heap
# allocation stay those of the portable build, of Debian's prebuilt Ceres and of a consumer
# compiled without the flag: the libraries only need a CPU with this machine's instruction set.
# Results may differ from the portable build's in the last digits (FMA, wider vectors).
# Not safe with a prebuilt Ceres: Ceres and hamilton instantiate the same Eigen templates (GEMM,
# SVD, …) and the linker keeps one copy of each, so AVX and SSE2 copies that size their work
# buffers by their own packet width can end up mixed in one program (an ODR violation). With
# Debian's libceres.a the native test_batch_solver aborts with a corrupted heap inside Eigen's
# BDCSVD in ceres::Covariance's DENSE_SVD path (BatchSolver.CovarianceEqualsCeresCovariance*),
# most likely for this reason. Use it only with a Ceres
# built with the same -march=native (docs/bench-notes/bench-scale.md).
option(HAMILTON_NATIVE_CERES "With HAMILTON_NATIVE: the Ceres found was itself built with -march=native on this CPU" OFF)
if(HAMILTON_NATIVE AND NOT HAMILTON_NATIVE_CERES)
  message(FATAL_ERROR "HAMILTON_NATIVE=ON needs a Ceres (and every other Eigen-based library linked in) built with the "
                      "same -march=native: with a prebuilt Ceres such as Debian's, AVX and SSE2 copies of the Eigen templates "
                      "both use get mixed at link time and the program can corrupt memory. If yours is, add "
                      "-DHAMILTON_NATIVE_CERES=ON; otherwise leave HAMILTON_NATIVE off.")
endif()
if(HAMILTON_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native HAMILTON_HAS_MARCH_NATIVE)
  if(NOT HAMILTON_HAS_MARCH_NATIVE)
    message(FATAL_ERROR "HAMILTON_NATIVE=ON: ${CMAKE_CXX_COMPILER} does not accept -march=native")
  endif()
  add_compile_options(-march=native)
  add_compile_definitions(EIGEN_MAX_ALIGN_BYTES=16)
  # g++ 12 at -O3 reports -Warray-bounds on Eigen's AVX packet paths for small fixed-size vectors
  # (a 4-double load from a Vector3d temporary on a branch that never runs for size 3): false
  # positives inside Eigen, which -Werror would turn into a failed build. The portable build keeps
  # the warning for hamilton's code.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(hamilton_warnings INTERFACE -Wno-array-bounds)
  endif()
endif()

find_package(FastFloat REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(fmt REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ERFA REQUIRED IMPORTED_TARGET GLOBAL erfa)
include(cmake/HamiltonLibrary.cmake)

# The layers (docs/architecture.md): each library links only the ones below it.
#   core ← estimation (+ batch) ; core ← sky ; {estimation, sky} ← io ← {sim, evaluation} ; all ← app ← cli
add_subdirectory(internal)
add_subdirectory(core)
add_subdirectory(estimation)
add_subdirectory(sky)
add_subdirectory(io)
add_subdirectory(sim)
add_subdirectory(evaluation)

add_library(hamilton_hamilton INTERFACE)
add_library(hamilton::hamilton ALIAS hamilton_hamilton)
set_target_properties(hamilton_hamilton PROPERTIES EXPORT_NAME hamilton)
target_link_libraries(hamilton_hamilton INTERFACE hamilton::core hamilton::estimation hamilton::sky hamilton::io
                      hamilton::sim hamilton::evaluation)
if(TARGET hamilton_batch)
  target_link_libraries(hamilton_hamilton INTERFACE hamilton::batch)
endif()

if(HAMILTON_BUILD_CLI)
  add_subdirectory(app)
  add_subdirectory(cli)
endif()
if(HAMILTON_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(HAMILTON_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(HAMILTON_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()

# ---- install / export: find_package(hamilton CONFIG REQUIRED) ----
set(hamilton_installed_libs hamilton_core hamilton_estimation hamilton_sky hamilton_io hamilton_sim
    hamilton_evaluation hamilton_hamilton)
if(TARGET hamilton_batch)
  list(APPEND hamilton_installed_libs hamilton_batch)
endif()
install(TARGETS ${hamilton_installed_libs}
        EXPORT hamiltonTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# Only the public headers (each library's include/); private ones live beside the sources.
install(DIRECTORY core/include/ estimation/include/ sky/include/ io/include/ sim/include/ evaluation/include/
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT hamiltonTargets NAMESPACE hamilton::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hamilton)
configure_package_config_file(cmake/hamiltonConfig.cmake.in
        ${CMAKE_CURRENT_BINARY_DIR}/hamiltonConfig.cmake
        INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hamilton)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/hamiltonConfigVersion.cmake
        VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/hamiltonConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/hamiltonConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hamilton)
