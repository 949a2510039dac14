vn_test(test_cli SOURCES test_cli.cpp DEPS vn_core nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli PRIVATE VN_CLI_PATH="$<TARGET_FILE:vision-nav>")
add_dependencies(test_cli vision-nav)
vn_test(test_service THREADED SOURCES test_service.cpp DEPS vn_app vn_calibration vn_mavlink vn_httplib nlohmann_json::nlohmann_json)
vn_test(test_cli_tools SOURCES test_cli_tools.cpp DEPS vn_core vn_mavlink nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_tools PRIVATE VN_CLI_PATH="$<TARGET_FILE:vision-nav>")
add_dependencies(test_cli_tools vision-nav)
vn_test(test_cli_record SOURCES test_cli_record.cpp DEPS vn_capture vn_core nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_record PRIVATE VN_CLI_PATH="$<TARGET_FILE:vision-nav>")
add_dependencies(test_cli_record vision-nav)
vn_test(test_process SOURCES test_process.cpp DEPS vn_mavlink nlohmann_json::nlohmann_json)
target_compile_definitions(test_process PRIVATE VN_CLI_PATH="$<TARGET_FILE:vision-nav>")
add_dependencies(test_process vision-nav)
# Staged install + .deb (issue 7 item 8); runs the installed binary, so it needs it built.
add_test(NAME test_install COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_install.sh ${CMAKE_BINARY_DIR})
set_tests_properties(test_install PROPERTIES TIMEOUT 900)

# The VIO modes through the service on the simulator, with a test engine built from the SDK that
# answers frames with the simulator's truth (and misbehaves on demand): no real engine yet.
add_executable(vn_truth_engine truth_engine.cpp)
target_link_libraries(vn_truth_engine PRIVATE vn_engine_sdk vn_sim vn_options)
vn_test(test_service_vio THREADED SOURCES test_service_vio.cpp DEPS vn_app vn_calibration vn_mavlink nlohmann_json::nlohmann_json)
add_dependencies(test_service_vio vn_truth_engine)
target_compile_definitions(test_service_vio PRIVATE VN_TRUTH_ENGINE_PATH="$<TARGET_FILE:vn_truth_engine>")
