vn_module(flow
  SOURCES flow_processor.cpp reference_flow.cpp
  DEPS vn_core opencv_core opencv_imgproc opencv_video opencv_calib3d opencv_features2d)
