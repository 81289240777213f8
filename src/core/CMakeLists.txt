add_library(fpc_core chunk_history.cc atomic_file.cc json_limits.cc paths.cc progress.cc module.cc shard.cc)
target_link_libraries(fpc_core PRIVATE ${CMAKE_DL_LIBS})
target_compile_definitions(fpc_core PRIVATE FPC_MODULE_DIR="${PROJECT_BINARY_DIR}")
target_include_directories(fpc_core PUBLIC ${PROJECT_SOURCE_DIR}/src)
