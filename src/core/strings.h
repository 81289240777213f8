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

// The pieces of `s` between the separators (empty ones kept: "a++b" is {a, "", b}).
inline std::vector<std::string> split(const std::string& s, char separator) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (std::size_t at; (at = s.find(separator, start)) != std::string::npos; start = at + 1)
    out.push_back(s.substr(start, at - start));
  out.push_back(s.substr(start));
  return out;
}

// The first `n` bytes of `s`, marked as cut when it was longer (for error messages).
inline std::string truncate(std::string_view s, std::size_t n) {
  return s.size() <= n ? std::string(s) : std::string(s.substr(0, n)) + "... (" + std::to_string(s.size()) + " bytes)";
}

}  // namespace fpc
