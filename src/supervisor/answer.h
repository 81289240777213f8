// Answers in the supervisor's grammar (paper Sec. 3.4-3.5): "Yes." or "No." followed by at most
// one clause per axis, in the order x, y, z, rz (configurable): "Move <dir>. <Small|Large>." or
// "Rotate <dir>. <Small|Large>.", e.g. "No. Move up. Large. Move left. Small."
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "supervisor/language.h"

namespace fpc {

struct AxisClause {
  int sign = 0;  // +1, -1, or 0 for no clause on this axis
  Magnitude magnitude = Magnitude::kNone;
  bool present() const { return magnitude != Magnitude::kNone; }
  friend bool operator==(const AxisClause&, const AxisClause&) = default;
};

struct Answer {
  bool approve = true;                   // "Yes": the gripper change may go ahead
  std::array<AxisClause, kAxes> axes{};  // x, y, z, rz
  friend bool operator==(const Answer&, const Answer&) = default;
  bool has_correction() const;
};

// The delta the answer describes, [dx, dy, dz, drz] (paper: Text_trans(x,y,z), Text_rot(z)).
using AxisDelta = std::array<double, kAxes>;

// Text mapping of Sec. 3.4: per axis None if |d| <= delta_small, Small if <= delta_large, else
// Large; "Yes" when every axis is None. Axes whose direction the config does not allow get no
// clause (so an answer never uses a direction its prompt did not offer), but the answer stays
// "No." (bare when no allowed clause is left). Throws on NaN/Inf.
Answer classify_delta(const AxisDelta& delta, const LanguageConfig& config);
std::string render_answer(const Answer& answer, const LanguageConfig& config);
inline std::string render_delta(const AxisDelta& delta, const LanguageConfig& config) {
  return render_answer(classify_delta(delta, config), config);
}
// One clause as text, e.g. "Move up. Large." (axis must have a clause).
std::string render_clause(Axis axis, const AxisClause& clause, const LanguageConfig& config);

struct ParseResult {
  bool ok = false;
  Answer answer;
  std::string error;  // why the text was rejected, when !ok
};

// Parses a (possibly sloppy) model answer: any case, extra spaces and newlines, missing or
// doubled periods, clauses in any order, "Yes"/"No" followed by other words. Rejects, with a
// reason, text without a leading Yes/No, an unknown or disallowed direction, a direction used
// with the wrong verb, a missing magnitude, two clauses on one axis, a stray direction or
// magnitude outside a clause, and "Yes" followed by a correction. Never throws.
ParseResult parse_answer(std::string_view text, const LanguageConfig& config);

}  // namespace fpc
