vn_test(test_core SOURCES test_result.cpp test_time.cpp test_records.cpp test_config.cpp DEPS vn_core)
vn_test(test_core_threads THREADED SOURCES test_config_threads.cpp DEPS vn_core Threads::Threads)
