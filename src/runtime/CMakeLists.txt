# The closed loop, its supervisor backends (embedded, openai over HTTP, oracle), the evaluation
# and the report. No libtorch here: the embedded models come through libfpc_learn.so.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
pkg_check_modules(LIBCRYPTO REQUIRED IMPORTED_TARGET libcrypto)
find_package(Threads REQUIRED)
add_library(fpc_runtime safety.cc controller.cc policy_loader.cc sim_env.cc supervisor_http.cc supervisor_server.cc chat_wire.cc supervisor_eval.cc eval.cc eval_compare.cc eval_rows.cc eval_stats.cc report.cc
                        rollout_failures.cc)
target_link_libraries(fpc_runtime PUBLIC fpc_core fpc_fusion fpc_supervisor fpc_data fpc_sim fpc_learn_base fpc_policy
                                         nlohmann_json::nlohmann_json Threads::Threads
                                  PRIVATE PkgConfig::HTTPLIB PkgConfig::LIBCRYPTO)
