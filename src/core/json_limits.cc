#include "core/json_limits.h"

#include <stdexcept>

#include "core/strings.h"

namespace fpc {

int json_depth(std::string_view text, int limit) {
  int depth = 0, deepest = 0;
  bool in_string = false, escaped = false;
  for (const char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > deepest && (deepest = depth) > limit) return deepest;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return deepest;
}

namespace {

template <class Json>
Json parse_bounded(std::string_view text, const std::string& what, int max_depth) {
  if (json_depth(text, max_depth) > max_depth)
    throw std::runtime_error(what + ": JSON nested deeper than " + std::to_string(max_depth) +
                             " levels: " + truncate(text, 80));
  try {
    return Json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(what + ": not JSON (" + e.what() + "): " + truncate(text, 200));
  }
}

}  // namespace

nlohmann::json parse_json_bounded(std::string_view text, const std::string& what, int max_depth) {
  return parse_bounded<nlohmann::json>(text, what, max_depth);
}

nlohmann::ordered_json parse_ordered_json_bounded(std::string_view text, const std::string& what, int max_depth) {
  return parse_bounded<nlohmann::ordered_json>(text, what, max_depth);
}

std::string json_brief(const nlohmann::json& j, std::size_t max_chars) {
  if (j.is_array()) return "a list of " + std::to_string(j.size()) + " values";
  if (j.is_object()) {
    std::string keys;
    for (const auto& [k, v] : j.items()) {
      if (keys.size() > max_chars) {
        keys += ", ...";
        break;
      }
      keys += (keys.empty() ? "" : ", ") + k;
    }
    return "an object with keys " + truncate(keys, max_chars);
  }
  return truncate(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), max_chars);
}

}  // namespace fpc
