pkg_check_modules(FPC_LIBCRYPTO REQUIRED IMPORTED_TARGET libcrypto)
protobuf_generate(LANGUAGE cpp OUT_VAR FPC_PROTO_SRCS PROTOS proto/example.proto
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
# Shared: the generated code registers example.proto in libprotobuf's global descriptor pool,
# which must happen once per process even when the learn module (which needs it too) is loaded.
add_library(fpc_data_proto SHARED ${FPC_PROTO_SRCS})
set_target_properties(fpc_data_proto PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_include_directories(fpc_data_proto PUBLIC ${PROJECT_BINARY_DIR}/src ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(fpc_data_proto PUBLIC protobuf::libprotobuf)
target_compile_options(fpc_data_proto PRIVATE -w)

add_library(fpc_data crc32c.cc tfrecord.cc example.cc rlds.cc dataset_spec.cc failure_labels.cc failure_writer.cc failure_dataset.cc
                     hdf5_loader.cc lerobot.cc lerobot_meta.cc lerobot_query.cc lerobot_writer.cc jpeg.cc inspect.cc preview.cc png.cc rlds_writer.cc base64.cc image_decode.cc)
target_link_libraries(fpc_data PUBLIC fpc_core fpc_supervisor fpc_data_proto nlohmann_json::nlohmann_json
                      PRIVATE JPEG::JPEG PNG::PNG PkgConfig::FPC_LIBCRYPTO)

# HDF5 reading, loaded by fpc_data on first use (see hdf5_module.h).
add_library(fpc_hdf5 MODULE hdf5_episodes.cc dataset_spec.cc jpeg.cc)
target_include_directories(fpc_hdf5 PRIVATE ${HDF5_INCLUDE_DIRS})
target_link_libraries(fpc_hdf5 PRIVATE fpc_supervisor fpc_core nlohmann_json::nlohmann_json JPEG::JPEG
                      ${HDF5_CXX_LIBRARIES} ${HDF5_C_LIBRARIES})
set_target_properties(fpc_hdf5 PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR} CXX_VISIBILITY_PRESET hidden)
add_dependencies(fpc_data fpc_hdf5)

# LeRobot datasets: parquet through DuckDB, video through libav, loaded by lerobot_query.cc on first use
# (see lerobot_module.h). libduckdb.so is copied beside the module, which finds it through $ORIGIN.
if(FPC_HAVE_DUCKDB)
  add_library(fpc_lerobot MODULE lerobot_module.cc)
  target_include_directories(fpc_lerobot PRIVATE ${PROJECT_SOURCE_DIR}/src ${DUCKDB_INCLUDE_DIR})
  configure_file(${DUCKDB_LIBRARY} ${PROJECT_BINARY_DIR}/libduckdb.so COPYONLY)
  target_link_libraries(fpc_lerobot PRIVATE PkgConfig::LIBAV ${PROJECT_BINARY_DIR}/libduckdb.so)
  set_target_properties(fpc_lerobot PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
                        CXX_VISIBILITY_PRESET hidden BUILD_RPATH "$ORIGIN" INSTALL_RPATH "$ORIGIN")
  add_dependencies(fpc_data fpc_lerobot)
endif()
