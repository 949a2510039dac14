if(TARGET vn_capture_sim)
  vn_test(test_capture_sim
    SOURCES test_sim_source.cpp
    DEPS vn_capture_sim)
endif()
