#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>

#include "apps/commands.h"
#include "apps/option_checks.h"

int main(int argc, char** argv) {
  CLI::App app{"fpc: FPC-VLA, a VLA policy with a failure-predicting VLM supervisor and dual-stream action fusion"};
  app.require_subcommand(1);
  fpc::apps::add_fuse_command(app);
  fpc::apps::add_answer_command(app);
  fpc::apps::add_prompt_command(app);
  fpc::apps::add_inspect_command(app);
  fpc::apps::add_gen_data_command(app);
  fpc::apps::add_shard_of_command(app);
  fpc::apps::add_sim_command(app);
  fpc::apps::add_learn_commands(app);
  fpc::apps::add_runtime_commands(app);
  fpc::apps::add_option_checks(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const fpc::apps::ExitStatus& e) {
    return e.code;
  } catch (const std::exception& e) {
    std::cerr << "fpc: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
