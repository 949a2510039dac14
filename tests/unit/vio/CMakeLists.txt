# Filter tests (vio-filter helper) and front-end tests (vio-frontend helper), one target each.
file(GLOB vn_vio_filter_tests ${CMAKE_CURRENT_SOURCE_DIR}/test_vio_filter*.cpp)
if(vn_vio_filter_tests)
  set(vn_vio_filter_deps vn_vio)
  if(TARGET vn_sim)
    list(APPEND vn_vio_filter_deps vn_sim)
  endif()
  vn_test(test_vio_filter SOURCES ${vn_vio_filter_tests} DEPS ${vn_vio_filter_deps})
endif()
file(GLOB vn_vio_frontend_tests ${CMAKE_CURRENT_SOURCE_DIR}/test_vio_frontend*.cpp)
if(vn_vio_frontend_tests)
  vn_test(test_vio_frontend SOURCES ${vn_vio_frontend_tests} DEPS vn_vio vn_sim)
endif()
# The engine binary (vio-frontend helper): its IPC glue, the worker thread, and the real binary
# spawned by the real supervisor (THREADED: the worker and the supervisor's child process).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test_vio_engine_binary.cpp AND TARGET vision-nav-vio)
  vn_test(test_vio_engine_binary THREADED SOURCES test_vio_engine_binary.cpp
    DEPS vn_vio_engine_ipc vn_shim vn_sim)
  add_dependencies(test_vio_engine_binary vision-nav-vio)
  target_compile_definitions(test_vio_engine_binary PRIVATE
    VN_VIO_ENGINE_PATH="$<TARGET_FILE:vision-nav-vio>")
endif()
