add_executable(fpc main.cc option_checks.cc cmd_fuse.cc cmd_language.cc cmd_data.cc cmd_sim.cc cmd_learn.cc cmd_runtime.cc language_options.cc)
target_link_libraries(fpc PRIVATE fpc_fusion fpc_supervisor fpc_data fpc_sim fpc_learn_base fpc_runtime fpc_serve nlohmann_json::nlohmann_json CLI11::CLI11)
set_target_properties(fpc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_dependencies(fpc fpc_learn_module)
