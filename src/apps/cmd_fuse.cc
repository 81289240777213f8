// fpc fuse: dual-stream (or baseline) fusion over a stream of chunks on standard input.
// In:  one JSON line per control step t = 0, 1, ...: {"chunk": [[7 numbers] x H]} (row 0 = step t).
// Out: one JSON line per step: {"t": t, "action": [7 numbers]}.
#include <cmath>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "fusion/fusion_stream.h"

namespace fpc::apps {

namespace {

struct FuseOptions {
  std::string method = "dual-stream";
  FusionConfig config;
};

std::vector<Action> read_chunk(const std::string& line) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(line);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::invalid_argument(std::string("not valid JSON (") + e.what() + ")");
  }
  if (!j.is_object() || !j.contains("chunk")) throw std::invalid_argument("expected an object with field 'chunk'");
  const auto& rows = j["chunk"];
  if (!rows.is_array() || rows.empty())
    throw std::invalid_argument("field 'chunk': expected a non-empty array of rows");
  std::vector<Action> chunk(rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const auto& row = rows[r];
    if (!row.is_array() || row.size() != kActionDim)
      throw std::invalid_argument("field 'chunk' row " + std::to_string(r) + ": expected 7 numbers");
    for (int i = 0; i < kActionDim; ++i) {
      if (!row[i].is_number())
        throw std::invalid_argument("field 'chunk' row " + std::to_string(r) + " column " + std::to_string(i) +
                                    ": not a number");
      chunk[r][i] = row[i].get<double>();
    }
  }
  return chunk;
}

int run_fuse(const FuseOptions& options) {
  FusionConfig config = options.config;
  config.method = parse_fusion_method(options.method);
  config.validate();
  std::optional<FusionStream> stream;
  std::string line;
  long t = 0;
  while (std::getline(std::cin, line)) {
    const long line_number = t + 1;
    try {
      const std::vector<Action> chunk = read_chunk(line);
      if (!stream) stream.emplace(config, static_cast<int>(chunk.size()));
      if (static_cast<int>(chunk.size()) != stream->history().horizon())
        throw std::invalid_argument("field 'chunk': " + std::to_string(chunk.size()) +
                                    " rows, but the first line had " + std::to_string(stream->history().horizon()));
      const Action fused = stream->step(chunk);
      for (double v : fused.v)
        if (!std::isfinite(v))
          throw std::invalid_argument(
              "the fused action is not finite: the chunks' values are too large to fuse in double precision "
              "(products of two of them overflow)");
      nlohmann::ordered_json out = {{"t", t}, {"action", fused.v}};
      std::cout << out.dump() << '\n' << std::flush;
    } catch (const std::exception& e) {
      std::cerr << "fpc fuse: stdin line " << line_number << ": " << e.what() << "\n";
      return 1;
    }
    ++t;
  }
  return 0;
}

}  // namespace

void add_fuse_command(CLI::App& app) {
  auto options = std::make_shared<FuseOptions>();
  CLI::App* cmd = app.add_subcommand("fuse", "fuse action chunks read as JSON lines from standard input");
  cmd->add_option("--method", options->method, "dual-stream, latest, mean, no-decay, act or adaptive")
      ->capture_default_str();
  cmd->add_option("--alpha", options->config.alpha, "similarity scale alpha")->capture_default_str();
  cmd->add_option("--lambda", options->config.lambda, "time-decay coefficient lambda")->capture_default_str();
  cmd->add_option("--beta", options->config.beta, "regularisation factor beta in [0, 1)")->capture_default_str();
  cmd->add_option("--eps", options->config.eps, "cosine-similarity epsilon")->capture_default_str();
  cmd->add_option("--history", options->config.history, "chunks fused per step N (0 = the chunk length)")
      ->capture_default_str();
  cmd->add_option("--act-k", options->config.act_k, "ACT temporal-ensembling coefficient")->capture_default_str();
  cmd->callback([options] {
    const int rc = run_fuse(*options);
    if (rc != 0) throw ExitStatus{rc};
  });
}

}  // namespace fpc::apps
