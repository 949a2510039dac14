vn_bench(bench_shim_ring SOURCES bench_shim_ring.cpp DEPS vn_engine_sdk)
