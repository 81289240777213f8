// LanguageConfig as JSON (a header of its own: nlohmann's <iomanip> must not reach the parser).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "supervisor/language.h"

namespace fpc {

// The language as JSON (stored with failure datasets and supervisor models, so a supervisor
// answers in the words it learned): {"delta_small", "delta_large", "directions": [8 words, +x
// -x +y -y +z -z +rz -rz], "allowed": [words], "clause_order": ["x", "y", "z", "rz"]}.
nlohmann::json to_json(const LanguageConfig& language);
// Throws std::invalid_argument naming `where` and the field.
LanguageConfig language_from_json(const nlohmann::json& j, const std::string& where);
bool same_language(const LanguageConfig& a, const LanguageConfig& b);

}  // namespace fpc
