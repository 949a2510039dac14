vn_test(test_capture
  SOURCES test_convert.cpp test_sequencer.cpp test_v4l2.cpp test_video.cpp
  DEPS vn_capture)
vn_test(test_capture_dataset THREADED
  SOURCES test_dataset.cpp
  DEPS vn_capture)
