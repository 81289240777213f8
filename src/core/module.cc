#include "core/module.h"

#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace fpc {

void* load_module_entry(const std::string& name, const char* entry) {
  static std::mutex mutex;
  static std::map<std::string, void*> handles;
  std::lock_guard<std::mutex> lock(mutex);
  namespace fs = std::filesystem;
  const std::string file = "libfpc_" + name + ".so";
  void*& handle = handles[file];
  if (!handle) {
    std::vector<std::string> candidates;
    std::string env = "FPC_" + name + "_MODULE";
    std::transform(env.begin(), env.end(), env.begin(), [](unsigned char c) { return std::toupper(c); });
    if (const char* path = std::getenv(env.c_str())) candidates.emplace_back(path);
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) {
      candidates.push_back((exe.parent_path() / file).string());
      candidates.push_back((exe.parent_path().parent_path() / file).string());
      candidates.push_back((exe.parent_path().parent_path() / "lib" / "fpc" / file).string());
    }
    // Next to the object this code is in (the Python extension installed with its modules).
    Dl_info self{};
    if (::dladdr(reinterpret_cast<void*>(&load_module_entry), &self) && self.dli_fname)
      candidates.push_back((fs::path(self.dli_fname).parent_path() / file).string());
#ifdef FPC_MODULE_DIR
    candidates.push_back(std::string(FPC_MODULE_DIR) + "/" + file);
#endif
    std::string tried, error;
    for (const std::string& path : candidates) {
      tried += (tried.empty() ? "" : ", ") + path;
      if (!fs::exists(path)) continue;
      if ((handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL))) break;
      error = ::dlerror();
    }
    if (!handle)
      throw std::runtime_error("fpc module " + file + " not found or not loadable (tried: " + tried + ")" +
                               (error.empty() ? "" : ": " + error));
  }
  void* symbol = ::dlsym(handle, entry);
  if (!symbol) throw std::runtime_error("fpc module " + file + " has no entry point " + entry);
  return symbol;
}

}  // namespace fpc
