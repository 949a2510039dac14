# Fault injection through the real service on the simulator (issue 12 §2). An integration test,
# in its own folder so it builds without touching tests/integration/.
vn_test(test_fault_injection THREADED SOURCES test_rangefinder_recovery.cpp test_fc_link_loss.cpp
        test_sensor_faults.cpp test_service_faults.cpp
        DEPS vn_app vn_calibration vn_mavlink vn_httplib nlohmann_json::nlohmann_json)
target_include_directories(test_fault_injection PRIVATE ${CMAKE_SOURCE_DIR}/tests)
