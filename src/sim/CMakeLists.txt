vn_module(sim
  SOURCES camera_model.cpp procedural_texture.cpp texture.cpp renderer.cpp scene.cpp trajectory.cpp
          trajectory_file.cpp imu_model.cpp range_model.cpp simulator.cpp dataset_writer.cpp
  DEPS vn_core opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp fmt::fmt)
# The simulator is test infrastructure that renders ~300k pixels per frame and evaluates Eigen
# geometry at 1 kHz: unoptimised it makes every test that uses it ~50x slower. Its numeric files
# are always built with -O2 (debug info and sanitizers still apply).
set_source_files_properties(camera_model.cpp procedural_texture.cpp renderer.cpp scene.cpp trajectory.cpp
  imu_model.cpp range_model.cpp simulator.cpp PROPERTIES COMPILE_OPTIONS "-O2")
