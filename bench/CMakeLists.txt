# Google Benchmark programs: speed goals are measured here, never asserted in tests.
add_executable(bench_fusion bench_fusion.cc)
target_link_libraries(bench_fusion PRIVATE fpc_fusion benchmark::benchmark)
add_executable(bench_answer bench_answer.cc)
target_link_libraries(bench_answer PRIVATE fpc_supervisor benchmark::benchmark)
add_executable(bench_sim bench_sim.cc)
target_link_libraries(bench_sim PRIVATE fpc_sim benchmark::benchmark)
add_executable(bench_learn bench_learn.cc)
target_link_libraries(bench_learn PRIVATE fpc_learn benchmark::benchmark)
