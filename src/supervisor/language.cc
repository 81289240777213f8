#include "supervisor/language.h"

#include <cctype>
#include <cmath>
#include <stdexcept>

namespace fpc {

Direction direction_of_slot(int slot) { return Direction{static_cast<Axis>(slot / 2), slot % 2 == 0 ? +1 : -1}; }

std::string_view axis_name(Axis axis) {
  static constexpr std::string_view names[] = {"x", "y", "z", "rz"};
  return names[static_cast<int>(axis)];
}

std::string_view magnitude_word(Magnitude m) {
  switch (m) {
    case Magnitude::kSmall:
      return "Small";
    case Magnitude::kLarge:
      return "Large";
    case Magnitude::kNone:
      break;
  }
  return "None";
}

std::string normalise_word(std::string_view word) {
  std::string out;
  out.reserve(word.size());
  for (char c : word) {
    if (c == '-' || c == ' ') continue;
    out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  }
  return out;
}

DirectionMap::DirectionMap() {
  static constexpr const char* table1[kDirections] = {"forward", "backward",         "left",     "right", "up",
                                                      "down",    "counterclockwise", "clockwise"};
  for (int s = 0; s < kDirections; ++s) {
    words_[s] = table1[s];
    keys_[s] = normalise_word(table1[s]);
  }
}

DirectionMap::DirectionMap(const std::array<std::string, kDirections>& words) {
  for (int s = 0; s < kDirections; ++s) keys_[s].clear();
  for (int s = 0; s < kDirections; ++s) set_word(direction_of_slot(s), words[s]);
}

void DirectionMap::set_word(Direction d, std::string word) {
  std::string key = normalise_word(word);
  if (key.empty()) throw std::invalid_argument("direction map: empty word for axis " + std::string(axis_name(d.axis)));
  for (const char c : key)
    if (!std::isalpha(static_cast<unsigned char>(c)))
      throw std::invalid_argument("direction map: word '" + word + "' must be letters, hyphens and spaces");
  for (int s = 0; s < kDirections; ++s)
    if (s != d.slot() && keys_[s] == key)
      throw std::invalid_argument("direction map: word '" + word + "' already names another direction");
  words_[d.slot()] = std::move(word);
  keys_[d.slot()] = std::move(key);
}

DirectionSet DirectionSet::full() {
  DirectionSet s;
  for (int i = 0; i < kDirections; ++i) s.insert(direction_of_slot(i));
  return s;
}

DirectionSet DirectionSet::paper() {
  DirectionSet s;
  for (int i = 2; i < kDirections; ++i) s.insert(direction_of_slot(i));  // all but forward/backward
  return s;
}

DirectionSet DirectionSet::parse(std::string_view spec, const DirectionMap& map) {
  if (spec == "full") return full();
  if (spec == "paper") return paper();
  DirectionSet set;
  while (!spec.empty()) {
    const auto comma = spec.find(',');
    const std::string_view item = spec.substr(0, comma);
    const std::string key = normalise_word(item);
    bool found = false;
    for (int s = 0; s < kDirections && !found; ++s) {
      if (map.key(direction_of_slot(s)) == key) {
        set.insert(direction_of_slot(s));
        found = true;
      }
    }
    if (!found) throw std::invalid_argument("direction set: unknown direction '" + std::string(item) + "'");
    spec = comma == std::string_view::npos ? std::string_view{} : spec.substr(comma + 1);
  }
  if (set.empty()) throw std::invalid_argument("direction set: no directions given");
  return set;
}

std::array<Axis, kAxes> parse_clause_order(std::string_view spec) {
  std::array<Axis, kAxes> order{};
  int n = 0;
  unsigned seen = 0;
  const std::string original(spec);
  while (!spec.empty()) {
    const auto comma = spec.find(',');
    const std::string_view item = spec.substr(0, comma);
    int axis = -1;
    for (int a = 0; a < kAxes; ++a)
      if (item == axis_name(static_cast<Axis>(a))) axis = a;
    if (axis < 0 || n == kAxes || (seen >> axis & 1u))
      throw std::invalid_argument("clause order '" + original + "': expected a permutation of x,y,z,rz");
    seen |= 1u << axis;
    order[n++] = static_cast<Axis>(axis);
    spec = comma == std::string_view::npos ? std::string_view{} : spec.substr(comma + 1);
  }
  if (n != kAxes) throw std::invalid_argument("clause order '" + original + "': expected a permutation of x,y,z,rz");
  return order;
}

void LanguageConfig::validate() const {
  if (!(std::isfinite(delta_small) && delta_small >= 0))
    throw std::invalid_argument("language config: delta_small must be >= 0");
  if (!(std::isfinite(delta_large) && delta_large >= delta_small))
    throw std::invalid_argument("language config: delta_large must be >= delta_small");
  if (allowed.empty()) throw std::invalid_argument("language config: the allowed direction set is empty");
  unsigned seen = 0;
  for (Axis a : clause_order) seen |= 1u << static_cast<int>(a);
  if (seen != 0xFu) throw std::invalid_argument("language config: clause_order must be a permutation of x,y,z,rz");
}

}  // namespace fpc
