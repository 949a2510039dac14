vn_test(test_rangefinder SOURCES test_tfluna.cpp test_lidarlite.cpp test_vl53l1x.cpp
  test_relay_sim.cpp test_range_noise.cpp DEPS vn_rangefinder util)
target_include_directories(test_rangefinder PRIVATE ${CMAKE_SOURCE_DIR}/tests)
vn_test(test_rangefinder_threads THREADED SOURCES test_rangefinder_threads.cpp
  DEPS vn_rangefinder util)
target_include_directories(test_rangefinder_threads PRIVATE ${CMAKE_SOURCE_DIR}/tests)
