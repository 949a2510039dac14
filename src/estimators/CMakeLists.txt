vn_module(estimators
  SOURCES
    registry.cpp
    null_estimator.cpp
    optical_flow.cpp
    gyro_bias.cpp
    hybrid.cpp
  DEPS vn_core vn_flow vn_imu)
