vn_bench(bench_calibration
  SOURCES bench_calibration.cpp
  DEPS vn_calibration vn_calibration_testing opencv_imgcodecs)
