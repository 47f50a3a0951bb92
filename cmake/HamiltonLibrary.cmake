# hamilton_add_library(NAME SOURCES... [PUBLIC deps...] [PRIVATE deps...])
# One static library of the project: target hamilton_NAME, alias hamilton::NAME, archive
# libhamilton_NAME.a, public headers in ${CMAKE_CURRENT_SOURCE_DIR}/include (installed), private
# headers beside the sources in src/ (never installed). hamilton's warnings apply to its own sources
# only; nothing private reaches a consumer.
function(hamilton_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(hamilton_${name} STATIC ${ARG_SOURCES})
  add_library(hamilton::${name} ALIAS hamilton_${name})
  set_target_properties(hamilton_${name} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME hamilton_${name}
                        POSITION_INDEPENDENT_CODE ON)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/include)
    target_include_directories(hamilton_${name} PUBLIC
      $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  endif()
  target_include_directories(hamilton_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(hamilton_${name} PUBLIC ${ARG_PUBLIC}
                        PRIVATE ${ARG_PRIVATE} $<BUILD_INTERFACE:hamilton_warnings>)
  target_compile_features(hamilton_${name} PUBLIC cxx_std_20)
endfunction()
