// Command-line options of the supervisor's language, shared by every command that renders,
// parses or prompts, so they all speak the same words.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "supervisor/correction.h"
#include "supervisor/language.h"

namespace fpc::apps {

struct LanguageOptions {
  std::string directions = "full";
  std::string clause_order = "x,y,z,rz";
  LanguageConfig language;
  CorrectionConfig correction;

  void add_to(CLI::App& command);
  // Builds and validates language/correction from the parsed options; throws on bad values.
  void resolve();
};

}  // namespace fpc::apps
