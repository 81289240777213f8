// The answer parser. It runs on every supervisor reply, so it never allocates on the accepting
// path: words are string_views into the text, matched against the normalised direction keys.
#include <cctype>
#include <optional>

#include "supervisor/answer.h"

namespace fpc {

namespace {

bool is_word_char(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '\''; }

char lower(char c) { return static_cast<char>(std::tolower(static_cast<unsigned char>(c))); }

// Does the concatenation of the words (hyphens dropped, case folded) equal key?
bool matches(std::string_view key, std::string_view w1, std::string_view w2 = {}) {
  std::size_t i = 0;
  for (std::string_view w : {w1, w2}) {
    for (char c : w) {
      if (c == '-') continue;
      if (i == key.size() || lower(c) != key[i]) return false;
      ++i;
    }
  }
  return i == key.size();
}

class Words {
 public:
  explicit Words(std::string_view text) : text_(text) {}
  // Next word, or an empty view at the end.
  std::string_view next() {
    while (true) {
      while (pos_ < text_.size() && !is_word_char(text_[pos_])) ++pos_;
      const std::size_t start = pos_;
      bool has_alnum = false;
      for (; pos_ < text_.size() && is_word_char(text_[pos_]); ++pos_)
        has_alnum = has_alnum || std::isalnum(static_cast<unsigned char>(text_[pos_]));
      if (has_alnum || pos_ == start) return text_.substr(start, pos_ - start);  // skip lone dashes
    }
  }
  std::string_view peek() const {
    Words copy = *this;
    return copy.next();
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
};

std::optional<Magnitude> magnitude_of(std::string_view w) {
  if (matches("small", w)) return Magnitude::kSmall;
  if (matches("large", w)) return Magnitude::kLarge;
  return std::nullopt;
}

// Matches a direction of one or two words at the reader, consuming them when found.
std::optional<Direction> take_direction(Words& words, const DirectionMap& map, std::string_view first) {
  const std::string_view second = words.peek();
  for (int s = 0; s < kDirections; ++s)
    if (matches(map.key(direction_of_slot(s)), first)) return direction_of_slot(s);
  if (!second.empty())
    for (int s = 0; s < kDirections; ++s)
      if (matches(map.key(direction_of_slot(s)), first, second)) {
        words.next();
        return direction_of_slot(s);
      }
  return std::nullopt;
}

ParseResult reject(std::string reason) { return ParseResult{false, Answer{}, std::move(reason)}; }

std::string quoted(std::string_view w) {
  std::string q;  // appended piecewise: "'" + std::string(w) trips GCC 12's -Wrestrict (PR 105329)
  q.reserve(w.size() + 2);
  q.push_back('\'');
  q.append(w);
  q.push_back('\'');
  return q;
}

}  // namespace

ParseResult parse_answer(std::string_view text, const LanguageConfig& config) {
  const DirectionMap& map = config.directions;
  Words words(text);
  const std::string_view first = words.next();
  if (first.empty()) return reject("empty answer: it must start with 'Yes' or 'No'");

  ParseResult result;
  result.ok = true;
  if (matches("yes", first)) {
    // Trailing words are fine ("Yes, close it."); a correction after Yes contradicts it.
    for (std::string_view w = words.next(); !w.empty(); w = words.next()) {
      if (!matches("move", w) && !matches("rotate", w)) continue;
      const std::string_view next = words.peek();
      if (!next.empty() && take_direction(words, map, words.next()))
        return reject("'Yes' followed by a correction (" + quoted(w) + " " + quoted(next) + ")");
    }
    return result;
  }
  if (!matches("no", first)) return reject("answer must start with 'Yes' or 'No', got " + quoted(first));
  result.answer.approve = false;

  for (std::string_view w = words.next(); !w.empty(); w = words.next()) {
    const bool move = matches("move", w);
    const bool rotate = !move && matches("rotate", w);
    if (!move && !rotate) {
      // A direction directly followed by a magnitude is a clause that lost its verb; anything
      // else is a filler word ("No, the gripper is too high.").
      Words ahead = words;
      if (take_direction(ahead, map, w) && magnitude_of(ahead.next()))
        return reject("clause without 'Move' or 'Rotate' at " + quoted(w));
      continue;
    }
    const std::string_view dir_word = words.next();
    if (dir_word.empty()) return reject(quoted(w) + " at the end of the answer, without a direction");
    const std::optional<Direction> dir = take_direction(words, map, dir_word);
    if (!dir) return reject("unknown direction " + quoted(dir_word) + " after " + quoted(w));
    if (dir->is_rotation() != rotate)
      return reject(quoted(dir_word) + (rotate ? " is not a rotation: use 'Move'" : " is a rotation: use 'Rotate'"));
    if (!config.allowed.contains(*dir))
      return reject("direction " + quoted(dir_word) + " is not among the directions the prompt allows");
    const std::string_view mag_word = words.next();
    const std::optional<Magnitude> mag = magnitude_of(mag_word);
    if (!mag)
      return reject("missing magnitude after " + quoted(std::string(w) + " " + std::string(dir_word)) +
                    " (expected 'Small' or 'Large'" + (mag_word.empty() ? "" : ", got " + quoted(mag_word)) + ")");
    AxisClause& slot = result.answer.axes[static_cast<int>(dir->axis)];
    if (slot.present())
      return reject("two clauses on axis " + std::string(axis_name(dir->axis)) + " (" +
                    render_clause(dir->axis, slot, config) + " and " +
                    render_clause(dir->axis, {dir->sign, *mag}, config) + ")");
    slot = AxisClause{dir->sign, *mag};
  }
  return result;
}

}  // namespace fpc
