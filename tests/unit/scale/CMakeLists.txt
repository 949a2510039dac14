vn_test(test_scale SOURCES test_mavlink_ladder.cpp DEPS vn_scale)
