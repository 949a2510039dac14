vn_test(test_flow SOURCES test_flow_processor.cpp DEPS vn_flow opencv_imgproc opencv_calib3d)
