vn_bench(bench_sim_render SOURCES bench_sim_render.cpp DEPS vn_sim opencv_imgproc)
