add_library(fpc_core chunk_history.cc atomic_file.cc progress.cc)
target_include_directories(fpc_core PUBLIC ${PROJECT_SOURCE_DIR}/src)
