# Every dependency is a Debian 12 package (scripts/install-deps installs them).
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs video calib3d features2d videoio aruco)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(msgpack REQUIRED CONFIG NAMES msgpack msgpackc-cxx)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tl-expected REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(APRILTAG REQUIRED IMPORTED_TARGET apriltag)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

# Debian builds cpp-httplib as a shared library with OpenSSL/zlib/brotli support; its pkg-config
# file carries the matching defines, which the header's class layouts depend on.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(vn_httplib INTERFACE)
target_link_libraries(vn_httplib INTERFACE PkgConfig::HTTPLIB Threads::Threads)

if(VN_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(VN_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()
