add_library(fpc_fusion fusion_config.cc dual_stream.cc ensembles.cc fusion_stream.cc)
target_link_libraries(fpc_fusion PUBLIC fpc_core)
