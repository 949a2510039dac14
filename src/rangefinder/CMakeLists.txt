# mavlink/generated/messages.hpp is used for its plain message structs only (no vn_mavlink
# symbols), so this module does not link vn_mavlink and builds while the codec is in flux.
vn_module(rangefinder
  SOURCES base.cpp tfluna_uart.cpp lidarlite_i2c.cpp vl53l1x_i2c.cpp relay.cpp sim.cpp
  DEPS vn_core vn_hal Threads::Threads)
