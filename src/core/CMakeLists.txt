vn_module(core
  SOURCES result.cpp time.cpp records.cpp config.cpp fs.cpp link_url.cpp
  DEPS Eigen3::Eigen fmt::fmt tl::expected opencv_core yaml-cpp)
