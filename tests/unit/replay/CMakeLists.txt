# vn_app is the service module; replay lives there (src/app/replay.*).
if(TARGET vn_app)
  vn_test(test_replay
    SOURCES test_trajectory_eval.cpp test_replay.cpp test_ate_yaw.cpp test_replay_vio.cpp
    DEPS vn_app vn_capture vn_sim)
endif()
