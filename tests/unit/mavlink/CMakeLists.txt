vn_test(test_mavlink SOURCES test_codec.cpp DEPS vn_mavlink)
