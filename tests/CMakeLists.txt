# One folder per module under unit/, plus integration/. Globbed like src/.
file(GLOB VN_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/unit/* ${CMAKE_CURRENT_SOURCE_DIR}/integration)
list(SORT VN_TEST_DIRS)
foreach(dir IN LISTS VN_TEST_DIRS)
  if(EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
