vn_bench(bench_flow_speed SOURCES bench_flow_speed.cpp DEPS vn_flow opencv_imgproc opencv_video)
