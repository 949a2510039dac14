vn_test(test_app_api THREADED SOURCES test_http_api.cpp test_event_bus.cpp DEPS vn_app vn_httplib)
vn_test(test_sim_run SOURCES test_sim_run.cpp DEPS vn_app)
vn_test(test_hardware_sources SOURCES test_hardware_sources.cpp DEPS vn_app)
target_include_directories(test_hardware_sources PRIVATE ${CMAKE_SOURCE_DIR}/tests)
