# The API's own sources are compiled in (not vn_app, which pulls the whole service and simulator
# into an instrumented build); the backend calls the real camchain, bundle and mode parsers.
vn_fuzz(fuzz_http_api
  SOURCES fuzz_http_api.cpp ${CMAKE_SOURCE_DIR}/src/app/http_api.cpp ${CMAKE_SOURCE_DIR}/src/app/event_bus.cpp
  DEPS vn_calibration vn_core vn_httplib nlohmann_json::nlohmann_json)
