vn_test(test_calibration
  SOURCES test_aprilgrid.cpp test_detection.cpp test_intrinsics.cpp test_timeshift.cpp
          test_camchain.cpp test_runner.cpp
  DEPS vn_calibration vn_calibration_testing opencv_imgcodecs opencv_imgproc yaml-cpp)
