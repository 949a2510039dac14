vn_module(mavlink
  SOURCES generated/messages.cpp crc.cpp codec.cpp
  DEPS vn_core fmt::fmt tl::expected)
