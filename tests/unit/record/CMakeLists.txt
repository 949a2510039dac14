# Recording library (src/app/record.*): threads (capture, writer, main loop) → THREADED (TSan).
# Frames are written as raw PGM here: OpenCV imgcodecs' first use initialises GDAL with a
# lock-order inversion TSan reports (see tests/unit/capture).
vn_test(test_record THREADED SOURCES test_record.cpp DEPS vn_app)
