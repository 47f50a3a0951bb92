hamilton_add_test(test_core_quaternion test_quaternion.cpp)
hamilton_add_test(test_core_rotation test_rotation.cpp)
hamilton_add_test(test_core_manifold test_manifold.cpp)
hamilton_add_test(test_core_euler test_euler.cpp)
hamilton_add_test(test_core_kinematics test_kinematics.cpp)
hamilton_add_test(test_core_frames test_frames.cpp)
hamilton_add_test(test_core_pointing test_pointing.cpp)
hamilton_add_test(test_core_jet test_jet.cpp LIBS Ceres::ceres)
# frames.hpp must reject mismatched frame chains at compile time. compile_fail/frames_mismatch.cpp
# compiles cleanly as is (core.frames.compile_ok proves the file itself is valid) and must fail
# with HAMILTON_EXPECT_COMPILE_ERROR=N, which adds one mismatched expression (case list in the file).
get_target_property(hamilton_frames_eigen_includes Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
set(hamilton_frames_cf_command ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -Wall -Wextra -Wpedantic -Werror
    -I${PROJECT_SOURCE_DIR}/core/include)
foreach(dir IN LISTS hamilton_frames_eigen_includes)
  list(APPEND hamilton_frames_cf_command -isystem ${dir})
endforeach()
set(hamilton_frames_cf_source ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/frames_mismatch.cpp)
add_test(NAME core.frames.compile_ok COMMAND ${hamilton_frames_cf_command} ${hamilton_frames_cf_source})
set(hamilton_frames_cf_cases rotation_times_rotation rotation_times_vector transform_wrong_frame
    relative_different_reference vector_sum_across_frames)
set(hamilton_frames_cf_index 1)
foreach(case IN LISTS hamilton_frames_cf_cases)
  add_test(NAME core.frames.compile_fail.${case}
           COMMAND ${hamilton_frames_cf_command} -DHAMILTON_EXPECT_COMPILE_ERROR=${hamilton_frames_cf_index}
                   ${hamilton_frames_cf_source})
  set_tests_properties(core.frames.compile_fail.${case} PROPERTIES WILL_FAIL TRUE)
  math(EXPR hamilton_frames_cf_index "${hamilton_frames_cf_index} + 1")
endforeach()
# ... and it fails for the intended reason: our static_assert, not some unrelated error.
add_test(NAME core.frames.compile_fail.diagnostic
         COMMAND ${hamilton_frames_cf_command} -DHAMILTON_EXPECT_COMPILE_ERROR=1 ${hamilton_frames_cf_source})
set_tests_properties(core.frames.compile_fail.diagnostic PROPERTIES
                     PASS_REGULAR_EXPRESSION "hamilton frame mismatch: Rotation<A, B> \\* Rotation<C, D> needs B == C")
