vn_test(test_health SOURCES test_prearm.cpp test_snapshot.cpp DEPS vn_health)
