vn_test(test_estimator_registry SOURCES test_registry.cpp DEPS vn_estimators)
