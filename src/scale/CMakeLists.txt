vn_module(scale
  SOURCES mavlink_ladder.cpp
  DEPS vn_core)
