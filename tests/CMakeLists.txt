# One folder per module under unit/, plus integration/. Globbed like src/.
vn_add_subdirs(${CMAKE_CURRENT_SOURCE_DIR}/unit/* ${CMAKE_CURRENT_SOURCE_DIR}/integration)
