# Each benchmark folder under bench/ with a CMakeLists.txt; globbed like src/.
vn_add_subdirs(${CMAKE_CURRENT_SOURCE_DIR}/*)
