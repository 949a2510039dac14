# Scripted service for the dashboard's browser tests (tests/browser): the real vn::app::HttpApi
# and EventBus with a scripted ApiBackend. Run by tests/browser, not by ctest. http_api.cpp and
# event_bus.cpp are compiled here rather than linking vn_app so the fixture does not pull in the
# whole service (every sensor, estimator and the simulator) just to serve JSON.
add_executable(dashboard_fixture_server
  ${CMAKE_SOURCE_DIR}/tests/browser/fixture_server/main.cpp
  ${CMAKE_SOURCE_DIR}/src/app/http_api.cpp
  ${CMAKE_SOURCE_DIR}/src/app/event_bus.cpp)
target_include_directories(dashboard_fixture_server PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(dashboard_fixture_server PRIVATE vn_health vn_calibration vn_core vn_httplib
  nlohmann_json::nlohmann_json fmt::fmt Threads::Threads vn_options)
