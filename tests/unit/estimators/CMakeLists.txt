vn_test(test_estimator_registry SOURCES test_registry.cpp DEPS vn_estimators)
vn_test(test_optical_flow SOURCES test_optical_flow.cpp DEPS vn_estimators)
vn_test(test_gyro_bias SOURCES test_gyro_bias.cpp DEPS vn_estimators)
vn_test(test_hybrid SOURCES test_hybrid.cpp DEPS vn_estimators)
