find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
# CSI cameras: optional. Debian 12 ships libcamera-dev 0.0.3.
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)

set(capture_sources base.cpp convert.cpp v4l2_source.cpp dataset.cpp
    dataset_source.cpp dataset_recorder.cpp video_source.cpp)
if(LIBCAMERA_FOUND)
  list(APPEND capture_sources libcamera_source.cpp)
endif()

vn_module(capture
  SOURCES ${capture_sources}
  DEPS vn_core vn_hal PkgConfig::TURBOJPEG opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio
       yaml-cpp spdlog::spdlog fmt::fmt Threads::Threads)

if(LIBCAMERA_FOUND)
  target_link_libraries(vn_capture PUBLIC PkgConfig::LIBCAMERA)
  target_compile_definitions(vn_capture PUBLIC VN_HAVE_LIBCAMERA=1)
  message(STATUS "capture: libcamera ${LIBCAMERA_VERSION} found, building the CSI source")
else()
  message(STATUS "capture: libcamera not found, no CSI source (apt install libcamera-dev)")
endif()
