vn_module(calibration
  SOURCES aprilgrid.cpp detector.cpp intrinsics.cpp timeshift.cpp camchain.cpp runner.cpp
  DEPS vn_core PkgConfig::APRILTAG opencv_core opencv_imgproc opencv_imgcodecs opencv_calib3d
       opencv_aruco yaml-cpp nlohmann_json::nlohmann_json fmt::fmt)

# Simulated calibration sessions for tests and the benchmark (renders through vn_sim's camera).
vn_module(calibration_testing
  SOURCES testing/board_view.cpp
  DEPS vn_calibration vn_sim opencv_imgproc)
# Rendering ~10⁷ rays per frame: optimise even in Debug so tests stay quick.
target_compile_options(vn_calibration_testing PRIVATE -O2)
