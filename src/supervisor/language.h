// The supervisor's language (paper Sec. 3.4, Table 1): four axes, a direction word per axis and
// sign, two magnitudes. LanguageConfig is the immutable configuration shared by the prompt
// builder, the answer renderer and the answer parser, so all three speak the same words.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>

namespace fpc {

// The axes in the order the answer lists them: x, y, z, rotation about z.
enum class Axis : std::uint8_t { kX = 0, kY = 1, kZ = 2, kRz = 3 };
inline constexpr int kAxes = 4;
enum class Magnitude : std::uint8_t { kNone = 0, kSmall, kLarge };

// A direction is an axis and a sign; its slot indexes per-direction tables.
struct Direction {
  Axis axis;
  int sign;  // +1 or -1
  int slot() const { return static_cast<int>(axis) * 2 + (sign < 0 ? 1 : 0); }
  bool is_rotation() const { return axis == Axis::kRz; }
};
inline constexpr int kDirections = 8;
Direction direction_of_slot(int slot);

std::string_view axis_name(Axis axis);         // "x", "y", "z", "rz"
std::string_view magnitude_word(Magnitude m);  // "Small", "Large"

// The word for each direction. Default: paper Table 1 (BridgeV2, robot base frame):
// +x forward, -x backward, +y left, -y right, +z up, -z down, +rz counterclockwise, -rz clockwise.
// An embodiment whose frame differs overrides words (e.g. swaps left/right).
class DirectionMap {
 public:
  DirectionMap();
  // Words in slot order: +x, -x, +y, -y, +z, -z, +rz, -rz. Throws on empty or repeated words.
  explicit DirectionMap(const std::array<std::string, kDirections>& words);
  const std::string& word(Direction d) const { return words_[d.slot()]; }
  // Normalised form used for matching (lower case, no hyphens or spaces).
  const std::string& key(Direction d) const { return keys_[d.slot()]; }
  // Throws std::invalid_argument if the word is empty or already names another direction.
  void set_word(Direction d, std::string word);

 private:
  std::array<std::string, kDirections> words_;
  std::array<std::string, kDirections> keys_;
};

// The set of directions a prompt offers and an answer may use (a bit per slot).
class DirectionSet {
 public:
  static DirectionSet full();   // all eight (default: Table 1 and the text mapping use x)
  static DirectionSet paper();  // the paper's prompt text: up/down/left/right/clockwise/counterclockwise
  // "full", "paper", or a comma-separated list of direction words of `map`.
  static DirectionSet parse(std::string_view spec, const DirectionMap& map);

  bool contains(Direction d) const { return (bits_ >> d.slot()) & 1u; }
  void insert(Direction d) { bits_ |= static_cast<std::uint8_t>(1u << d.slot()); }
  bool empty() const { return bits_ == 0; }
  friend bool operator==(DirectionSet, DirectionSet) = default;

 private:
  std::uint8_t bits_ = 0;
};

struct LanguageConfig {
  double delta_small = 0.01;  // |delta| <= delta_small: no clause
  double delta_large = 0.1;   // |delta| >  delta_large: Large, else Small
  DirectionMap directions;
  DirectionSet allowed = DirectionSet::full();
  // Order of the clauses in an answer. Default: x, y, z, rz, as the paper's text mapping
  // concatenates them; the paper's own prompt examples list z before y ("Move up. Large. Move
  // left. Small."), which is the order x, z, y, rz.
  std::array<Axis, kAxes> clause_order{Axis::kX, Axis::kY, Axis::kZ, Axis::kRz};

  void validate() const;  // throws std::invalid_argument naming the field
};

// "x,y,z,rz" style spec of a clause order (a permutation of the four axes).
std::array<Axis, kAxes> parse_clause_order(std::string_view spec);

// Normalises a word for matching: lower case ASCII, hyphens and spaces dropped.
std::string normalise_word(std::string_view word);

}  // namespace fpc
