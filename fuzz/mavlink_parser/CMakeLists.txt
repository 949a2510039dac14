vn_fuzz(fuzz_mavlink_parser SOURCES fuzz_mavlink_parser.cpp DEPS vn_mavlink)
