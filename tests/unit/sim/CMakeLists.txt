vn_test(test_sim
  SOURCES test_camera.cpp test_render.cpp test_trajectory.cpp test_imu.cpp test_range.cpp
          test_simulator.cpp test_dataset.cpp test_sim_scene.cpp
  DEPS vn_sim opencv_video opencv_imgcodecs)
