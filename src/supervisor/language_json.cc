#include "supervisor/language_json.h"

#include <stdexcept>

namespace fpc {

nlohmann::json to_json(const LanguageConfig& l) {
  nlohmann::json words = nlohmann::json::array(), allowed = nlohmann::json::array(), order = nlohmann::json::array();
  for (int s = 0; s < kDirections; ++s) {
    const Direction d = direction_of_slot(s);
    words.push_back(l.directions.word(d));
    if (l.allowed.contains(d)) allowed.push_back(l.directions.word(d));
  }
  for (Axis a : l.clause_order) order.push_back(std::string(axis_name(a)));
  return {{"delta_small", l.delta_small},
          {"delta_large", l.delta_large},
          {"directions", words},
          {"allowed", allowed},
          {"clause_order", order}};
}

LanguageConfig language_from_json(const nlohmann::json& j, const std::string& where) {
  LanguageConfig l;
  try {
    l.delta_small = j.at("delta_small").get<double>();
    l.delta_large = j.at("delta_large").get<double>();
    std::array<std::string, kDirections> words;
    if (j.at("directions").size() != kDirections) throw std::invalid_argument("'directions': expected 8 words");
    for (int s = 0; s < kDirections; ++s)
      words[static_cast<std::size_t>(s)] = j["directions"][static_cast<std::size_t>(s)];
    l.directions = DirectionMap(words);
    std::string allowed;
    for (const auto& w : j.at("allowed")) allowed += (allowed.empty() ? "" : ",") + w.get<std::string>();
    l.allowed = DirectionSet::parse(allowed, l.directions);
    std::string order;
    for (const auto& a : j.at("clause_order")) order += (order.empty() ? "" : ",") + a.get<std::string>();
    l.clause_order = parse_clause_order(order);
    l.validate();
  } catch (const std::exception& e) {
    throw std::invalid_argument(where + ": field 'language': " + e.what());
  }
  return l;
}

bool same_language(const LanguageConfig& a, const LanguageConfig& b) { return to_json(a) == to_json(b); }

}  // namespace fpc
