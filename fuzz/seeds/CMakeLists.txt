# Writes the seed corpora (fuzz/corpus/<target>/) from valid inputs made by our own encoders and
# writers: build fuzz_make_seeds and run it with the corpus folder (see fuzz/corpus/README).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE vn_mavlink vn_engine_sdk vn_calibration vn_core opencv_imgcodecs
                                              nlohmann_json::nlohmann_json)
