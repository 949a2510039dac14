vn_module(estimators
  SOURCES
    registry.cpp
    null_estimator.cpp
  DEPS vn_core)
