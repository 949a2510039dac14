vn_fuzz(fuzz_msp_parser SOURCES fuzz_msp_parser.cpp DEPS vn_mavlink)
