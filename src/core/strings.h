// Small text helpers shared by the commands, clients and error messages.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace fpc {

inline std::string join(const std::vector<std::string>& items, std::string_view separator = ", ") {
  std::string out;
  for (const auto& s : items) {
    if (!out.empty()) out += separator;
    out += s;
  }
  return out;
}

// The first `n` bytes of `s`, marked as cut when it was longer (for error messages).
inline std::string truncate(const std::string& s, std::size_t n) {
  return s.size() <= n ? s : s.substr(0, n) + "... (" + std::to_string(s.size()) + " bytes)";
}

}  // namespace fpc
