vn_module(rangefinder
  SOURCES base.cpp tfluna_uart.cpp lidarlite_i2c.cpp vl53l1x_i2c.cpp relay.cpp sim.cpp
  DEPS vn_core vn_hal vn_mavlink Threads::Threads)
