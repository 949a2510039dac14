vn_test(test_imu THREADED SOURCES test_time_aligner.cpp DEPS vn_imu)
vn_test(test_imu_sources SOURCES test_bmi088.cpp test_mavlink_imu.cpp test_sync_quality.cpp
  DEPS vn_imu)
target_include_directories(test_imu_sources PRIVATE ${CMAKE_SOURCE_DIR}/tests)
vn_test(test_imu_threads THREADED SOURCES test_imu_threads.cpp DEPS vn_imu)
target_include_directories(test_imu_threads PRIVATE ${CMAKE_SOURCE_DIR}/tests)
