vn_module(imu
  SOURCES time_aligner.cpp imu_source.cpp mavlink_imu.cpp bmi088_i2c.cpp sync_quality.cpp
  DEPS vn_core vn_hal Threads::Threads)
