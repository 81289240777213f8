// HDF5 support lives in a module (libfpc_hdf5.so) that fpc loads only when it reads an HDF5
// file: Debian's libhdf5 pulls in ~30 libraries (curl, TLS, Kerberos) that cost every fpc
// command 5 ms of start-up. This is the module's entry point.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "data/dataset_spec.h"
#include "data/episode.h"

namespace fpc {

struct Hdf5Api {
  std::int64_t (*count_demos)(const std::string& path);
  void (*for_each_episode)(const std::string& path, const DatasetSpec& spec, const std::string& camera, bool need_state,
                           const std::string& instruction_override, const std::function<bool(std::int64_t)>& want,
                           const std::function<void(Episode&)>& use,
                           const std::function<void(std::int64_t, const std::string&)>& bad);
};

}  // namespace fpc

extern "C" __attribute__((visibility("default"))) const fpc::Hdf5Api* fpc_hdf5_api();
