vn_test(test_autodetect SOURCES test_detect.cpp test_auto_flip.cpp DEPS vn_autodetect util)
target_include_directories(test_autodetect PRIVATE ${CMAKE_SOURCE_DIR}/tests)
