add_executable(vision-nav
  main.cpp
  cmd_check_config.cpp
  cmd_sim.cpp
  cmd_fc_setup.cpp
  cmd_calibrate.cpp
  cmd_detect.cpp
  cmd_replay.cpp
  cmd_record.cpp
  cmd_run.cpp
  cmd_serve_sim.cpp
)
target_link_libraries(vision-nav PRIVATE vn_app vn_mavlink vn_calibration vn_autodetect vn_estimators vn_sim vn_core
  CLI11::CLI11 vn_options)
install(TARGETS vision-nav RUNTIME DESTINATION bin)
