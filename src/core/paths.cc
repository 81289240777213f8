#include "core/paths.h"

#include <system_error>

namespace fpc {

namespace fs = std::filesystem;

bool is_path_component(std::string_view name) {
  if (name.empty() || name == "." || name == ".." || name.size() > 255) return false;
  for (const char c : name)
    if (c == '/' || c == '\\' || static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return false;
  return true;
}

bool stays_inside(const fs::path& relative) {
  if (relative.empty() || relative.is_absolute() || relative.has_root_name()) return false;
  for (const auto& part : relative)
    if (part == "..") return false;
  return true;
}

bool is_within(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  const fs::path ca = fs::weakly_canonical(fs::absolute(a), ec);
  if (ec) return false;
  const fs::path cb = fs::weakly_canonical(fs::absolute(b), ec);
  if (ec) return false;
  auto ia = ca.begin();
  for (auto ib = cb.begin(); ib != cb.end(); ++ib, ++ia) {
    if (ib->empty()) continue;  // the trailing "" of a path that ends in '/'
    if (ia == ca.end() || *ia != *ib) return false;
  }
  return true;
}

bool path_taken(const fs::path& path) {
  std::error_code ec;
  return fs::symlink_status(path, ec).type() != fs::file_type::not_found;  // unreadable counts as taken
}

}  // namespace fpc
