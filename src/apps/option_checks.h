// Every numeric option is checked where it is parsed, not where it is used: ports, counts, sizes
// and thresholds get their ranges by name, and no floating-point option takes nan or inf.
#pragma once

#include <CLI/CLI.hpp>

namespace fpc::apps {

// Walks the whole command tree (call after every command is added, before parsing).
void add_option_checks(CLI::App& app);

}  // namespace fpc::apps
