# Policy backends beside the embedded ones: remote VLA servers (openpi websocket, OpenVLA and
# CogACT REST) and the PolicySpecs that convert at their edge. No libtorch here.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(Threads REQUIRED)
add_library(fpc_policy msgpack_numpy.cc policy_spec.cc remote_policy.cc rest_answer.cc websocket.cc http_deadline.cc)
# websocketpp 0.8 does not compile as C++20.
set_source_files_properties(websocket.cc PROPERTIES COMPILE_OPTIONS -std=c++17)
target_include_directories(fpc_policy PRIVATE ${ASIO_INCLUDE_DIR})
target_link_libraries(fpc_policy PUBLIC fpc_core fpc_data fpc_learn_base nlohmann_json::nlohmann_json
                                 PUBLIC PkgConfig::HTTPLIB PRIVATE Threads::Threads)
