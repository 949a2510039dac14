vn_test(test_flow SOURCES test_flow_processor.cpp DEPS vn_flow opencv_imgproc opencv_calib3d)
# The estimator on the simulator; only where the simulator module is part of the tree.
if(TARGET vn_sim)
  vn_test(test_optical_flow_sim SOURCES test_optical_flow_sim.cpp DEPS vn_estimators vn_sim)
endif()
