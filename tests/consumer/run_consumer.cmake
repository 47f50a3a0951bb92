# cmake -P script: install, configure the consumer, build it, run it. Fails on any step.
file(REMOVE_RECURSE "${WORK_DIR}")
set(prefix "${WORK_DIR}/prefix")
function(step)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "step failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()
step(${CMAKE_COMMAND} --install "${HAMILTON_BUILD_DIR}" --prefix "${prefix}")

# Only public headers are installed: none names a private one ("batch/…", hamilton/internal/, a
# detail namespace) or includes Ceres, and each compiles on its own with nothing but the installed
# headers and Eigen on the include path (so a Ceres include anywhere would fail here).
file(GLOB_RECURSE installed_headers RELATIVE "${prefix}/include" "${prefix}/include/*")
list(LENGTH installed_headers n_headers)
if(n_headers EQUAL 0)
  message(FATAL_ERROR "no headers were installed under ${prefix}/include")
endif()
foreach(h IN LISTS installed_headers)
  if(NOT h MATCHES "^hamilton/(core|estimation|sky|io|sim|evaluation)/[a-z_/]+\\.hpp$")
    message(FATAL_ERROR "installed header outside the public folders: ${h}")
  endif()
  file(READ "${prefix}/include/${h}" text)
  if(text MATCHES "#include [<\"](ceres/|batch/|hamilton/internal/|hamilton/app/)" OR text MATCHES "namespace [a-z:]*detail *{")
    message(FATAL_ERROR "installed header ${h} includes or declares something private: ${CMAKE_MATCH_0}")
  endif()
  file(WRITE "${WORK_DIR}/headers/${h}.cpp" "#include <${h}>\n#include <${h}>\n")
  set(eigen_flags "")
  foreach(dir IN LISTS EIGEN_INCLUDE_DIRS)
    list(APPEND eigen_flags -isystem ${dir})
  endforeach()
  step(${CXX_COMPILER} -std=c++20 -fsyntax-only -Wall -Wextra -Wpedantic -Werror -I${prefix}/include ${eigen_flags}
       "${WORK_DIR}/headers/${h}.cpp")
endforeach()
message(STATUS "${n_headers} installed headers: each compiles alone without Ceres and names nothing private")
set(flags "")
if(SANITIZE)
  # The same Eigen allocation choice as the sanitized hamilton build (see the top-level CMakeLists.txt).
  set(flags "-fsanitize=address,undefined -DEIGEN_MALLOC_ALREADY_ALIGNED=1")
endif()
step(${CMAKE_COMMAND} -S "${CONSUMER_SOURCE_DIR}" -B "${WORK_DIR}/build" -G Ninja
     -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_CXX_COMPILER=${CXX_COMPILER}
     "-DCMAKE_CXX_FLAGS=${flags}" "-DCMAKE_EXE_LINKER_FLAGS=${flags}")
step(${CMAKE_COMMAND} --build "${WORK_DIR}/build")
step("${WORK_DIR}/build/consumer")
# The README's example on a dataset made by the installed program.
step("${prefix}/bin/hamilton" simulate default --seed 2 --out "${WORK_DIR}/data")
step("${WORK_DIR}/build/estimate_example" "${WORK_DIR}/data")
