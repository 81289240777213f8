# Configure-time probes: one per Debian package of the setup script. Each either finds the
# package's CMake config / header / library or compiles and links a tiny program against it,
# and stops with the package's name when it is missing. Fix: scripts/setup.sh installs them.
include(CheckCXXSourceCompiles)
find_package(PkgConfig REQUIRED)

function(fpc_missing package what)
  message(FATAL_ERROR "fpc: missing Debian package '${package}' (${what}). "
                      "Run scripts/setup.sh, or: apt-get install ${package}")
endfunction()

# fpc_probe(<package> <libraries> <source>): compile and link <source> against <libraries>.
function(fpc_probe package libraries source)
  string(MAKE_C_IDENTIFIER "FPC_PROBE_${package}" var)
  set(CMAKE_REQUIRED_LIBRARIES ${libraries})
  set(CMAKE_REQUIRED_QUIET ON)
  check_cxx_source_compiles("${source}" ${var})
  if(NOT ${var})
    fpc_missing(${package} "a program using it does not compile and link")
  endif()
  message(STATUS "fpc probe: ${package} ok")
endfunction()

# JSON, command line, logging
find_package(nlohmann_json 3 QUIET)
if(NOT nlohmann_json_FOUND)
  fpc_missing(nlohmann-json3-dev "nlohmann_jsonConfig.cmake not found")
endif()
fpc_probe(nlohmann-json3-dev nlohmann_json::nlohmann_json
  "#include <nlohmann/json.hpp>\nint main(){return nlohmann::json::parse(\"[1]\").size()==1?0:1;}")
find_package(CLI11 QUIET)
if(NOT CLI11_FOUND)
  fpc_missing(libcli11-dev "CLI11Config.cmake not found")
endif()
fpc_probe(libcli11-dev CLI11::CLI11 "#include <CLI/CLI.hpp>\nint main(){CLI::App a{\"x\"};return 0;}")
find_package(spdlog QUIET)
if(NOT spdlog_FOUND)
  fpc_missing(libspdlog-dev "spdlogConfig.cmake not found")
endif()
fpc_probe(libspdlog-dev spdlog::spdlog "#include <spdlog/spdlog.h>\nint main(){spdlog::set_level(spdlog::level::warn);return 0;}")

# tests and benchmarks
if(FPC_BUILD_TESTS)
  find_package(GTest QUIET)
  if(NOT GTest_FOUND)
    fpc_missing(libgtest-dev "GTestConfig.cmake not found")
  endif()
  find_package(benchmark QUIET)
  if(NOT benchmark_FOUND)
    fpc_missing(libbenchmark-dev "benchmarkConfig.cmake not found")
  endif()
endif()

# data: protobuf (tf.Example), images, HDF5, video
find_package(Protobuf QUIET)
if(NOT Protobuf_FOUND OR NOT Protobuf_PROTOC_EXECUTABLE)
  fpc_missing("libprotobuf-dev protobuf-compiler" "protobuf library or protoc not found")
endif()
fpc_probe(libprotobuf-dev protobuf::libprotobuf
  "#include <google/protobuf/message_lite.h>\nint main(){GOOGLE_PROTOBUF_VERIFY_VERSION;return 0;}")
find_package(JPEG QUIET)
if(NOT JPEG_FOUND)
  fpc_missing(libjpeg62-turbo-dev "libjpeg not found")
endif()
fpc_probe(libjpeg62-turbo-dev JPEG::JPEG
  "#include <cstdio>\n#include <jpeglib.h>\nint main(){jpeg_decompress_struct c; jpeg_error_mgr e; c.err=jpeg_std_error(&e); jpeg_create_decompress(&c); jpeg_destroy_decompress(&c); return 0;}")
find_package(PNG QUIET)
if(NOT PNG_FOUND)
  fpc_missing(libpng-dev "libpng not found")
endif()
fpc_probe(libpng-dev PNG::PNG "#include <png.h>\nint main(){return png_access_version_number()>0?0:1;}")
find_path(STB_INCLUDE_DIR stb/stb_image_write.h)
if(NOT STB_INCLUDE_DIR)
  fpc_missing(libstb-dev "stb/stb_image_write.h not found")
endif()
find_package(HDF5 QUIET COMPONENTS C CXX)
if(NOT HDF5_FOUND)
  fpc_missing(libhdf5-dev "HDF5 C++ API not found")
endif()
set(CMAKE_REQUIRED_INCLUDES ${HDF5_INCLUDE_DIRS})
fpc_probe(libhdf5-dev "${HDF5_CXX_LIBRARIES};${HDF5_C_LIBRARIES}"
  "#include <H5Cpp.h>\nint main(){H5::Exception::dontPrint();return 0;}")
unset(CMAKE_REQUIRED_INCLUDES)
pkg_check_modules(LIBAV QUIET IMPORTED_TARGET libavformat libavcodec libswscale libavutil)
if(NOT LIBAV_FOUND)
  fpc_missing("libavformat-dev libavcodec-dev libswscale-dev" "pkg-config modules not found")
endif()
fpc_probe(libavformat-dev PkgConfig::LIBAV
  "extern \"C\" {\n#include <libavformat/avformat.h>\n}\nint main(){return avformat_version()>0?0:1;}")

# physics and headless rendering (OSMesa only: linking EGL too breaks MuJoCo's GL loader)
find_package(mujoco QUIET)
if(NOT mujoco_FOUND)
  fpc_missing("libmujoco-dev libqhull-dev" "mujocoConfig.cmake not found (it needs Qhull's CMake target)")
endif()
fpc_probe(libmujoco-dev mujoco::mujoco "#include <mujoco/mujoco.h>\nint main(){return mj_version()>0?0:1;}")
pkg_check_modules(OSMESA QUIET IMPORTED_TARGET osmesa)
if(NOT OSMESA_FOUND)
  fpc_missing(libosmesa6-dev "pkg-config module osmesa not found")
endif()
fpc_probe(libosmesa6-dev PkgConfig::OSMESA
  "#include <GL/osmesa.h>\nint main(){return OSMesaGetCurrentContext()==nullptr?0:1;}")

# serving and remote policies
find_path(HTTPLIB_INCLUDE_DIR httplib.h)
find_library(HTTPLIB_LIBRARY cpp-httplib)
if(NOT HTTPLIB_INCLUDE_DIR OR NOT HTTPLIB_LIBRARY)
  fpc_missing(libcpp-httplib-dev "httplib.h or libcpp-httplib.so not found")
endif()
find_package(websocketpp QUIET)
find_path(ASIO_INCLUDE_DIR asio.hpp)
if(NOT websocketpp_FOUND)
  fpc_missing(libwebsocketpp-dev "websocketpp-config.cmake not found")
endif()
if(NOT ASIO_INCLUDE_DIR)
  fpc_missing(libasio-dev "asio.hpp not found")
endif()
find_package(msgpack-cxx QUIET CONFIG NAMES msgpack-cxx msgpack)
find_path(MSGPACK_INCLUDE_DIR msgpack.hpp)
if(NOT MSGPACK_INCLUDE_DIR)
  fpc_missing(libmsgpack-cxx-dev "msgpack.hpp not found")
endif()

# learning: libtorch (CPU) with OpenBLAS-OpenMP. Finding Torch is cheap; compiling against it is
# not (~15 s per translation unit), so the probe checks the config and a header only.
find_package(Torch QUIET)
if(NOT Torch_FOUND)
  fpc_missing(libtorch-dev "TorchConfig.cmake not found")
endif()
find_path(TORCH_API_HEADER torch/torch.h PATHS ${TORCH_INCLUDE_DIRS} NO_DEFAULT_PATH)
if(NOT TORCH_API_HEADER)
  fpc_missing(libtorch-dev "torch/torch.h not found in ${TORCH_INCLUDE_DIRS}")
endif()
find_file(OPENBLAS_OPENMP libopenblas.so.0 PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/openblas-openmp
  NO_DEFAULT_PATH)
if(NOT OPENBLAS_OPENMP)
  fpc_missing(libopenblas0-openmp "libopenblas in openblas-openmp/ not found (libtorch would use a slow BLAS)")
endif()

# DuckDB's C library (parquet for LeRobot datasets): not a Debian package; scripts/setup.sh puts
# npm's libduckdb.so and the duckdb.h of the same release into deps/duckdb.
set(FPC_DUCKDB_DIR ${PROJECT_SOURCE_DIR}/deps/duckdb CACHE PATH "where scripts/setup.sh put DuckDB")
find_path(DUCKDB_INCLUDE_DIR duckdb.h PATHS ${FPC_DUCKDB_DIR}/include NO_DEFAULT_PATH)
find_library(DUCKDB_LIBRARY duckdb PATHS ${FPC_DUCKDB_DIR}/node_modules/@duckdb/node-bindings-linux-x64
             NO_DEFAULT_PATH)
if(DUCKDB_INCLUDE_DIR AND DUCKDB_LIBRARY)
  set(FPC_HAVE_DUCKDB ON)
  message(STATUS "fpc probe: DuckDB ${DUCKDB_LIBRARY}")
elseif(SKBUILD)
  message(WARNING "fpc: DuckDB not found in ${FPC_DUCKDB_DIR}: this build reads no LeRobot datasets")
else()
  message(FATAL_ERROR "fpc: DuckDB not found in ${FPC_DUCKDB_DIR} (duckdb.h, libduckdb.so). Run scripts/setup.sh")
endif()

# Debian's python for cross-checks (tests) and TorchScript exports; not needed to build a wheel
# (pip install .: the python running pip builds the module, and tests are left out).
set(FPC_PYTHON /usr/bin/python3 CACHE FILEPATH "Debian python3 with numpy/torch/h5py")
if(FPC_BUILD_TESTS)
  execute_process(COMMAND ${FPC_PYTHON} -c "import numpy, torch, h5py, google.protobuf, crc32c"
    RESULT_VARIABLE py_rc OUTPUT_QUIET ERROR_QUIET)
  if(NOT py_rc EQUAL 0)
    fpc_missing("python3-numpy python3-torch python3-h5py python3-protobuf python3-crc32c"
                "${FPC_PYTHON} cannot import them")
  endif()
endif()
message(STATUS "fpc probes: all dependencies present")
