vn_test(test_shim SOURCES test_ipc.cpp test_channel.cpp test_frame_ring.cpp DEPS vn_engine_sdk)
vn_test(test_shim_threads THREADED SOURCES test_frame_ring_threads.cpp DEPS vn_engine_sdk Threads::Threads)

# A misbehaving-on-demand engine built on the SDK; the supervisor tests copy it into a temp
# install's vendor/ dir and spawn it from there.
add_executable(vn_fake_engine fake_engine.cpp)
target_link_libraries(vn_fake_engine PRIVATE vn_engine_sdk vn_options)
vn_test(test_shim_engine SOURCES test_engine.cpp test_vio_estimator.cpp test_vio_frames.cpp DEPS vn_shim vn_mavlink)
add_dependencies(test_shim_engine vn_fake_engine)
target_compile_definitions(test_shim_engine PRIVATE VN_FAKE_ENGINE_PATH="$<TARGET_FILE:vn_fake_engine>")
