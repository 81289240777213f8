# Google Benchmark programs: speed goals are measured here, never asserted in tests.
add_executable(bench_fusion bench_fusion.cc)
target_link_libraries(bench_fusion PRIVATE fpc_fusion benchmark::benchmark)
add_executable(bench_answer bench_answer.cc)
target_link_libraries(bench_answer PRIVATE fpc_supervisor benchmark::benchmark)
add_executable(bench_sim bench_sim.cc)
target_link_libraries(bench_sim PRIVATE fpc_sim benchmark::benchmark)
add_executable(bench_learn bench_learn.cc)
target_link_libraries(bench_learn PRIVATE fpc_learn benchmark::benchmark)
add_executable(bench_runtime bench_runtime.cc)
target_link_libraries(bench_runtime PRIVATE fpc_runtime benchmark::benchmark)
# Not Google Benchmark: a client loop that bench/policy_latency.py alternates with openpi's own.
add_executable(bench_policy_client bench_policy_client.cc)
target_link_libraries(bench_policy_client PRIVATE fpc_policy)
