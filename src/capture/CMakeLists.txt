find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)

vn_module(capture
  SOURCES base.cpp convert.cpp v4l2_device.cpp v4l2_source.cpp dataset.cpp dataset_source.cpp
          dataset_recorder.cpp video_source.cpp
  DEPS vn_core PkgConfig::TURBOJPEG opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio
       yaml-cpp spdlog::spdlog fmt::fmt Threads::Threads)
