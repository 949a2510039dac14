vn_test(test_cli SOURCES test_cli.cpp DEPS vn_core nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli PRIVATE VN_CLI_PATH="$<TARGET_FILE:vision-nav>")
add_dependencies(test_cli vision-nav)
