# Needs the simulator module (src/sim).
if(TARGET vn_sim)
  vn_bench(bench_flow_accuracy SOURCES bench_flow_accuracy.cpp DEPS vn_estimators vn_flow vn_sim)
endif()
