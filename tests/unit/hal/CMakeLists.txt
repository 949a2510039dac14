vn_test(test_hal SOURCES test_fake_i2c.cpp test_serial_pty.cpp test_device_tree.cpp
  DEPS vn_hal util)
