# vision-nav-engine-sdk: the IPC v1 protocol (messages, channel, frame ring) plus the engine-side
# client; linked by the service and by every engine binary.
vn_module(engine_sdk
  SOURCES ipc.cpp channel.cpp frame_ring.cpp engine_sdk.cpp
  DEPS msgpackc-cxx fmt::fmt tl::expected rt)
set_target_properties(vn_engine_sdk PROPERTIES OUTPUT_NAME vision-nav-engine-sdk)
install(TARGETS vn_engine_sdk ARCHIVE DESTINATION lib)
install(FILES ipc.hpp channel.hpp frame_ring.hpp engine_sdk.hpp DESTINATION include/vision-nav/shim)
install(FILES ${CMAKE_SOURCE_DIR}/src/core/result.hpp DESTINATION include/vision-nav/core)

# The service side: engine registry, spawning and supervision.
vn_module(shim
  SOURCES engine.cpp vio_estimator.cpp
  DEPS vn_engine_sdk vn_core vn_estimators)
