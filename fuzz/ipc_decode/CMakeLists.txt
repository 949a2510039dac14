vn_fuzz(fuzz_ipc_decode SOURCES fuzz_ipc_decode.cpp DEPS vn_engine_sdk)
