# Without libtorch: tokenizer, normaliser, and the loader of the learn module.
add_library(fpc_learn_base tokenizer.cc normalizer.cc learn_loader.cc)
target_link_libraries(fpc_learn_base PUBLIC fpc_core nlohmann_json::nlohmann_json)

# Everything that needs libtorch (0.4 s to load): a static library for tests and benchmarks, and
# the module libfpc_learn.so that fpc loads on first use.
add_library(fpc_learn STATIC policy_model.cc policy_train.cc supervisor_train.cc torchscript_policy.cc torch_util.cc)
target_link_libraries(fpc_learn PUBLIC fpc_learn_base fpc_data fpc_supervisor ${TORCH_LIBRARIES})
target_compile_options(fpc_learn PRIVATE -Wno-unused-parameter -Wno-pedantic)

add_library(fpc_learn_module MODULE learn_module.cc)
target_link_libraries(fpc_learn_module PRIVATE fpc_learn)
set_target_properties(fpc_learn_module PROPERTIES OUTPUT_NAME fpc_learn LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
                                                  CXX_VISIBILITY_PRESET hidden)
