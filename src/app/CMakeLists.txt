vn_module(app
  SOURCES
    sim_run.cpp
    event_bus.cpp
    http_api.cpp
    replay.cpp
  DEPS vn_core vn_capture vn_estimators vn_sim vn_health vn_httplib nlohmann_json::nlohmann_json Threads::Threads)
