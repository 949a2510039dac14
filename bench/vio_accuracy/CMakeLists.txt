# Needs the simulator, the VIO engine and the trajectory evaluation (src/app/replay).
if(TARGET vn_sim AND TARGET vn_vio AND TARGET vn_app)
  vn_bench(bench_vio_accuracy SOURCES bench_vio_accuracy.cpp
    DEPS vn_vio vn_sim vn_app CLI11::CLI11)
  # Default --trajectories is <repo>/../shared/data/trajectories (read at run time, never copied).
  target_compile_definitions(bench_vio_accuracy PRIVATE VN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
