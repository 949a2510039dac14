vn_module(app
  SOURCES
    sim_run.cpp
    event_bus.cpp
    http_api.cpp
    replay.cpp
    record.cpp
    signals.cpp
    service.cpp
    hardware_sources.cpp
    saved_calibration.cpp
    health_socket.cpp
    fc_truth.cpp
    estimator_registry.cpp
    sim_service.cpp
    calib_session.cpp
  DEPS vn_core vn_shim vn_capture vn_capture_sim vn_estimators vn_vio_estimator vn_sim vn_health vn_httplib
       vn_mavlink vn_imu vn_rangefinder vn_scale vn_autodetect vn_calibration vn_calibration_testing opencv_imgproc PkgConfig::SYSTEMD nlohmann_json::nlohmann_json Threads::Threads)
