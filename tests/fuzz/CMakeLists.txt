# libFuzzer targets, one per reader. Built only with -DHAMILTON_FUZZ=ON and clang, in a build where
# every hamilton source is instrumented (the top-level CMakeLists adds -fsanitize=fuzzer-no-link).
# Each target becomes a ctest test that fuzzes for HAMILTON_FUZZ_SECONDS from a seed corpus and
# fails on any crash, leak or sanitizer report. A fixed -seed makes the gate repeatable: CI replays
# the mutation sequence that was checked before the commit (a faster machine only goes further
# along it). Fuzz deeper by hand with a random seed: build-fuzz/bin/fuzz_X -max_total_time=600 DIR.
set(HAMILTON_FUZZ_SECONDS 60 CACHE STRING "Seconds each fuzz target runs under ctest")

# hamilton_add_fuzzer(NAME SOURCE SEED_DIR)
function(hamilton_add_fuzzer name source seeds)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE hamilton::io hamilton::sim hamilton_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  add_test(NAME fuzz.${name}
           COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=halt_on_error=1
                   $<TARGET_FILE:${name}> -seed=1 -max_total_time=${HAMILTON_FUZZ_SECONDS} -timeout=10
                   -rss_limit_mb=2048 -print_final_stats=1 ${corpus} ${seeds})
  set_tests_properties(fuzz.${name} PROPERTIES TIMEOUT 900)
  file(MAKE_DIRECTORY ${corpus})
endfunction()

file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(src IN LISTS fuzz_sources)
  get_filename_component(name ${src} NAME_WE)
  hamilton_add_fuzzer(${name} ${src} ${CMAKE_CURRENT_SOURCE_DIR}/seeds/${name})
endforeach()
