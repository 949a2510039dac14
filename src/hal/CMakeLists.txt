vn_module(hal
  SOURCES i2c_bus.cpp fake_i2c_bus.cpp serial_port.cpp device_tree.cpp v4l2.cpp fake_v4l2.cpp
  DEPS vn_core fmt::fmt tl::expected)
