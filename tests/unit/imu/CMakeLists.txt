vn_test(test_imu THREADED SOURCES test_time_aligner.cpp DEPS vn_imu)
