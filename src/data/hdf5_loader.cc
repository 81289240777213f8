// count_hdf5_demos / for_each_hdf5_episode forward to libfpc_hdf5.so, loaded on first use.
#include <algorithm>
#include <cstdio>

#include "core/error.h"
#include "core/module.h"
#include "data/hdf5_episodes.h"
#include "data/hdf5_module.h"

namespace fpc {

namespace {

const Hdf5Api& api() {
  static const Hdf5Api* loaded = [] {
    try {
      return reinterpret_cast<const Hdf5Api* (*)()>(load_module_entry("hdf5", "fpc_hdf5_api"))();
    } catch (const std::runtime_error& e) {
      throw DataError(std::string("HDF5 support: ") + e.what());
    }
  }();
  return *loaded;
}

}  // namespace

std::int64_t count_hdf5_demos(const std::string& path) { return api().count_demos(path); }

void for_each_hdf5_episode(const std::string& path, const DatasetSpec& spec, const std::string& camera, bool need_state,
                           const std::string& instruction_override, const std::function<bool(std::int64_t)>& want,
                           const std::function<void(Episode&)>& use,
                           const std::function<void(std::int64_t, const std::string&)>& bad) {
  api().for_each_episode(path, spec, camera, need_state, instruction_override, want, use, bad);
}

bool is_hdf5_file(const std::string& path) {
  // The HDF5 signature sits at byte 0, 512, 1024, 2048, ... of the file.
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  static const char kSignature[8] = {'\x89', 'H', 'D', 'F', '\r', '\n', '\x1a', '\n'};
  char buf[8];
  bool found = false;
  for (long at = 0; at <= (1L << 20) && !found; at = at == 0 ? 512 : at * 2) {
    if (std::fseek(f, at, SEEK_SET) != 0 || std::fread(buf, 1, 8, f) != 8) break;
    found = std::equal(buf, buf + 8, kSignature);
  }
  std::fclose(f);
  return found;
}

}  // namespace fpc
