add_executable(vision-nav main.cpp cmd_check_config.cpp cmd_sim.cpp)
target_link_libraries(vision-nav PRIVATE vn_app vn_estimators vn_sim vn_core CLI11::CLI11 vn_options)
install(TARGETS vision-nav RUNTIME DESTINATION bin)
