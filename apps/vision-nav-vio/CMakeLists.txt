# vision-nav-vio: the built-in VIO engine binary (IPC v1 over the engine SDK, VioEngine inside).
# The IPC glue is a small library so tests can exercise it without a process.
add_library(vn_vio_engine_ipc STATIC engine_ipc.cpp)
target_include_directories(vn_vio_engine_ipc PUBLIC ${CMAKE_SOURCE_DIR}/apps)
target_link_libraries(vn_vio_engine_ipc PUBLIC vn_vio vn_engine_sdk opencv_imgproc Threads::Threads
  PRIVATE vn_options)

add_executable(vision-nav-vio main.cpp)
target_link_libraries(vision-nav-vio PRIVATE vn_vio_engine_ipc vn_options)
# The supervisor looks for registry binaries under <prefix>/vendor and <prefix>/libexec/vision-nav
# (shim::EngineOptions), and `vision-nav run` sets the prefix from its own location.
install(TARGETS vision-nav-vio RUNTIME DESTINATION libexec/vision-nav)
