vn_bench(bench_vio_frontend SOURCES bench_vio_frontend.cpp
  DEPS vn_vio vn_sim opencv_imgproc opencv_video opencv_calib3d)
