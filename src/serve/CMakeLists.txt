# Servers over the library: `fpc serve` (openpi's websocket protocol around a Controller).
add_library(fpc_serve policy_server.cc)
target_link_libraries(fpc_serve PUBLIC fpc_runtime fpc_policy)
