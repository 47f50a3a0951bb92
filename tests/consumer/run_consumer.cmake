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
