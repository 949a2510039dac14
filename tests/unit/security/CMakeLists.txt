# Security refusals (issue 12 §5): the API's bind, token and body caps over real loopback sockets,
# the calibration write path, and the shipped systemd unit and config.
vn_test(test_security_api THREADED SOURCES test_api_refusals.cpp DEPS vn_app vn_httplib)
vn_test(test_security_files SOURCES test_calibration_paths.cpp test_packaging.cpp DEPS vn_calibration vn_core opencv_imgcodecs)
