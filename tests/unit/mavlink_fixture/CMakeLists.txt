# Fixture for the node-mavlink cross-check (tests/node): emits our frames with their field values
# as JSON, and decodes frames node-mavlink produced. Run by tests/node, not by ctest.
add_executable(mavlink_fixture mavlink_fixture.cpp)
target_include_directories(mavlink_fixture PRIVATE ${CMAKE_SOURCE_DIR}/tests/unit/mavlink)
target_link_libraries(mavlink_fixture PRIVATE vn_mavlink nlohmann_json::nlohmann_json vn_options)
