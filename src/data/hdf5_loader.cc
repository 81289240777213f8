// count_hdf5_demos / for_each_hdf5_episode forward to libfpc_hdf5.so, loaded on first use.
#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <vector>

#include "core/error.h"
#include "data/hdf5_episodes.h"
#include "data/hdf5_module.h"

namespace fpc {

namespace {

const Hdf5Api& api() {
  static const Hdf5Api* loaded = [] {
    namespace fs = std::filesystem;
    std::vector<std::string> candidates;
    if (const char* env = std::getenv("FPC_HDF5_MODULE")) candidates.emplace_back(env);
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) {
      candidates.push_back((exe.parent_path() / "libfpc_hdf5.so").string());
      candidates.push_back((exe.parent_path().parent_path() / "libfpc_hdf5.so").string());
      candidates.push_back((exe.parent_path().parent_path() / "lib" / "fpc" / "libfpc_hdf5.so").string());
    }
#ifdef FPC_MODULE_DIR
    candidates.push_back(std::string(FPC_MODULE_DIR) + "/libfpc_hdf5.so");
#endif
    std::string tried, last_error;
    for (const std::string& path : candidates) {
      if (!fs::exists(path)) {
        tried += (tried.empty() ? "" : ", ") + path;
        continue;
      }
      if (void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL)) {
        if (auto* entry = reinterpret_cast<const Hdf5Api* (*)()>(::dlsym(handle, "fpc_hdf5_api"))) return entry();
        last_error = path + " has no fpc_hdf5_api";
      } else {
        last_error = ::dlerror();
      }
      tried += (tried.empty() ? "" : ", ") + path;
    }
    throw DataError("HDF5 support module libfpc_hdf5.so not found or not loadable (tried: " + tried + ")" +
                    (last_error.empty() ? "" : ": " + last_error));
    return static_cast<const Hdf5Api*>(nullptr);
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
