vn_module(imu
  SOURCES time_aligner.cpp
  DEPS vn_core)
