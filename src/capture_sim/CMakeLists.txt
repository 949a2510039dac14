# The simulator behind the CameraSource interface. A module of its own so vn_capture (a driver
# module) does not depend on the simulator. Built only when src/sim is in the tree.
if(EXISTS ${CMAKE_SOURCE_DIR}/src/sim/CMakeLists.txt)
  vn_module(capture_sim
    SOURCES sim_source.cpp
    DEPS vn_capture vn_sim)
endif()
