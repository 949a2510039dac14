vn_test(test_capture
  SOURCES test_convert.cpp test_sequencer.cpp test_v4l2.cpp test_video.cpp
  DEPS vn_capture)
# Recorder threads: no OpenCV imgcodecs in this binary (see test_dataset.cpp).
vn_test(test_capture_dataset THREADED
  SOURCES test_dataset.cpp
  DEPS vn_capture)
target_compile_definitions(test_capture_dataset PRIVATE VN_DATASET_TESTS_IMGCODECS=0)
vn_test(test_capture_dataset_png
  SOURCES test_dataset.cpp
  DEPS vn_capture)
target_compile_definitions(test_capture_dataset_png PRIVATE VN_DATASET_TESTS_IMGCODECS=1)
