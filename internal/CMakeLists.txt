# Private header-only helpers shared by several of hamilton's libraries (text in error messages,
# JSON with line numbers). Linked as $<BUILD_INTERFACE:hamilton::internal>, never installed: no
# installed header may include them (tests/consumer checks).
add_library(hamilton_internal INTERFACE)
add_library(hamilton::internal ALIAS hamilton_internal)
target_include_directories(hamilton_internal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
