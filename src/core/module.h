// fpc's optional modules: shared objects for features whose Debian libraries are expensive to
// load (libhdf5: curl, TLS, Kerberos; libav: ~130 libraries), loaded with dlopen the first time a
// command needs them, so every other command starts in ~2 ms. Search order: $FPC_<NAME>_MODULE,
// the executable's directory, its parent, <parent>/lib/fpc, the directory of the object this
// code is linked into (the installed Python package), and the build directory.
#pragma once

#include <string>

namespace fpc {

// Loads libfpc_<name>.so (once) and returns its symbol `entry`; throws std::runtime_error
// naming the places it looked.
void* load_module_entry(const std::string& name, const char* entry);

}  // namespace fpc
