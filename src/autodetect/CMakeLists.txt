vn_module(autodetect SOURCES auto_flip.cpp detect.cpp DEPS vn_core vn_hal vn_rangefinder vn_imu
              nlohmann_json::nlohmann_json fmt::fmt)
