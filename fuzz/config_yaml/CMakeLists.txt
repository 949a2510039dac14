vn_fuzz(fuzz_config_yaml SOURCES fuzz_config_yaml.cpp DEPS vn_core)
