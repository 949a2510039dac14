# libFuzzer targets, one folder each (fuzz/<target>/ with a CMakeLists.txt calling vn_fuzz and a
# seed corpus in fuzz/corpus/<target>/). Needs clang: CC=clang CXX=clang++ -DVN_FUZZ=ON.
function(vn_fuzz name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  set_property(GLOBAL APPEND PROPERTY VN_FUZZ_TARGETS ${name})
endfunction()
vn_add_subdirs(${CMAKE_CURRENT_SOURCE_DIR}/*)
