vn_test(test_shim SOURCES test_ipc.cpp test_channel.cpp test_frame_ring.cpp DEPS vn_engine_sdk)
vn_test(test_shim_threads THREADED SOURCES test_frame_ring_threads.cpp DEPS vn_engine_sdk Threads::Threads)
