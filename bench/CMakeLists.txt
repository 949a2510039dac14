# Each benchmark folder under bench/ with a CMakeLists.txt; globbed like src/.
file(GLOB VN_BENCH_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
list(SORT VN_BENCH_DIRS)
foreach(dir IN LISTS VN_BENCH_DIRS)
  if(EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
