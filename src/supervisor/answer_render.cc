#include <cmath>
#include <stdexcept>

#include "supervisor/answer.h"

namespace fpc {

bool Answer::has_correction() const {
  for (const auto& a : axes)
    if (a.present()) return true;
  return false;
}

Answer classify_delta(const AxisDelta& delta, const LanguageConfig& config) {
  Answer answer;
  bool off = false;  // some axis is over delta_small, whether or not its direction may be said
  for (int i = 0; i < kAxes; ++i) {
    const double d = delta[i];
    if (!std::isfinite(d))
      throw std::invalid_argument("answer: delta " + std::string(axis_name(static_cast<Axis>(i))) + " is not finite");
    const double m = std::abs(d);
    if (m <= config.delta_small) continue;
    off = true;
    const AxisClause clause{d > 0 ? +1 : -1, m <= config.delta_large ? Magnitude::kSmall : Magnitude::kLarge};
    if (!config.allowed.contains(Direction{static_cast<Axis>(i), clause.sign})) continue;
    answer.axes[i] = clause;
  }
  // A frame whose pose is off stays a failure: a direction the prompt does not offer drops its
  // clause, never the "No." (a bare "No." when no allowed clause is left).
  answer.approve = !off;
  return answer;
}

std::string render_clause(Axis axis, const AxisClause& clause, const LanguageConfig& config) {
  const Direction dir{axis, clause.sign};
  std::string text = dir.is_rotation() ? "Rotate " : "Move ";
  text += config.directions.word(dir);
  text += ". ";
  text += magnitude_word(clause.magnitude);
  text += '.';
  return text;
}

std::string render_answer(const Answer& answer, const LanguageConfig& config) {
  if (answer.approve) return "Yes.";
  std::string text = "No.";
  for (const Axis axis : config.clause_order) {
    const AxisClause& clause = answer.axes[static_cast<int>(axis)];
    if (!clause.present()) continue;
    text += ' ';
    text += render_clause(axis, clause, config);
  }
  return text;
}

}  // namespace fpc
