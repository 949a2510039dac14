vn_test(test_app_api THREADED SOURCES test_http_api.cpp test_event_bus.cpp test_calib_session.cpp
        DEPS vn_app vn_httplib vn_calibration_testing)
# The live view and the calibration wizard through the real service on the simulator.
vn_test(test_dashboard_service THREADED SOURCES test_dashboard_service.cpp DEPS vn_app vn_httplib)
target_include_directories(test_dashboard_service PRIVATE ${CMAKE_SOURCE_DIR}/tests)
vn_test(test_sim_run SOURCES test_sim_run.cpp DEPS vn_app)
target_include_directories(test_sim_run PRIVATE ${CMAKE_SOURCE_DIR}/tests)
vn_test(test_hardware_sources SOURCES test_hardware_sources.cpp DEPS vn_app)
target_include_directories(test_hardware_sources PRIVATE ${CMAKE_SOURCE_DIR}/tests)
vn_test(test_health_socket THREADED SOURCES test_health_socket.cpp DEPS vn_app)
vn_test(test_fc_truth SOURCES test_fc_truth.cpp DEPS vn_app)
vn_test(test_saved_calibration SOURCES test_saved_calibration.cpp DEPS vn_app)
