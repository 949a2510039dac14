# Built-in VIO engine (pure: no I/O). frontend.* belongs to the front-end helper.
set(vn_vio_sources dynamic_init.cpp engine.cpp msckf.cpp)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/frontend.cpp)
  list(APPEND vn_vio_sources frontend.cpp affine_patch.cpp)
endif()
vn_module(vio
  SOURCES ${vn_vio_sources}
  DEPS vn_core opencv_core opencv_imgproc opencv_video opencv_calib3d opencv_features2d)
# The engine as an estimators::Estimator in-process (replay --mode vio; vio-frontend helper).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/vio_estimator_adapter.cpp)
  vn_module(vio_estimator SOURCES vio_estimator_adapter.cpp DEPS vn_vio vn_estimators)
endif()
