#include "apps/language_options.h"

namespace fpc::apps {

void LanguageOptions::add_to(CLI::App& command) {
  command
      .add_option("--directions", directions,
                  "allowed directions: full, paper (no forward/backward), or a comma list of words")
      ->capture_default_str();
  command.add_option("--clause-order", clause_order, "order of the answer's clauses, a permutation of x,y,z,rz")
      ->capture_default_str();
  command.add_option("--delta-small", language.delta_small, "|delta| above this gets a clause")->capture_default_str();
  command.add_option("--delta-large", language.delta_large, "|delta| above this is Large")->capture_default_str();
  command.add_option("--small-step", correction.small_step, "correction step for Small")->capture_default_str();
  command.add_option("--large-step", correction.large_step, "correction step for Large")->capture_default_str();
}

void LanguageOptions::resolve() {
  language.allowed = DirectionSet::parse(directions, language.directions);
  language.clause_order = parse_clause_order(clause_order);
  language.validate();
  correction.validate();
}

}  // namespace fpc::apps
