vn_test(test_mavlink SOURCES test_codec.cpp test_link_url.cpp test_encoders.cpp test_router.cpp test_params.cpp DEPS vn_mavlink)
vn_test(test_mavlink_links THREADED SOURCES test_links.cpp test_sim_fc.cpp DEPS vn_mavlink util)
