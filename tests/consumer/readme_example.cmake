# cmake -P script: the README's CMake example program must be tests/consumer/project/estimate_example.cpp
# verbatim, so that what users copy is what CI compiles and runs (package.installed_consumer).
file(READ "${README}" readme)
file(READ "${EXAMPLE}" example)
string(FIND "${readme}" "${example}" at)
if(at EQUAL -1)
  message(FATAL_ERROR "README.md does not contain ${EXAMPLE} verbatim; copy the file into its C++ block")
endif()
