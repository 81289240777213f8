// The fpc command-line program: each command registers its subcommand on the app.
#pragma once

#include <CLI/CLI.hpp>

namespace fpc::apps {

// Thrown by a command that has already reported its error, to end fpc with this status.
struct ExitStatus {
  int code;
};

void add_fuse_command(CLI::App& app);
void add_answer_command(CLI::App& app);
void add_prompt_command(CLI::App& app);
void add_inspect_command(CLI::App& app);
void add_gen_data_command(CLI::App& app);
void add_shard_of_command(CLI::App& app);  // fpc shard-of SPEC
void add_sim_command(CLI::App& app);
void add_learn_commands(CLI::App& app);
void add_runtime_commands(CLI::App& app);

}  // namespace fpc::apps
