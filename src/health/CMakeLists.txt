vn_module(health
  SOURCES prearm.cpp snapshot.cpp
  DEPS vn_core nlohmann_json::nlohmann_json)
