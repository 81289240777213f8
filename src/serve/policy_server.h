// `fpc serve`: FPC as a policy server on openpi's websocket protocol, so openpi's own client
// and the harnesses built on it (LIBERO, ALOHA, DROID examples) drive FPC unchanged. Each
// connection has its own episode (a runtime::Controller): every observation runs policy ->
// chunk history -> dual-stream fusion -> keyframe trigger -> supervisor -> correction ->
// safety, and the answer is {"actions": [1, D]} in the harness's convention (its PolicySpec).
// With `chunk`, fpc is a plain policy server instead: the policy's chunk [H, D], no fusion and
// no supervisor (fpc's embedded models behind openpi's protocol).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "policy/remote_policy.h"
#include "policy/websocket.h"
#include "runtime/controller.h"
#include "runtime/supervisor_client.h"

namespace fpc::serve {

struct PolicyServeOptions {
  std::string policy = "models/policy";  // model directory, TorchScript file, or a policy server URL
  policy::RemoteOptions remote;          // when `policy` is a server
  std::string spec = "fpc";              // the harness's convention: a preset or a JSON file
  bool chunk = false;                    // serve the policy's chunk (no fusion, no supervisor)
  std::string supervisor = "embedded";   // embedded | openai | none
  std::string supervisor_model = "models/supervisor";
  runtime::OpenAiOptions openai;
  runtime::ControllerConfig controller;
  std::uint64_t seed = 0;      // episode seed when the harness sends no fpc/seed (episode e: seed + e)
  double episode_jump = 0.15;  // metres: a state this far from the last one starts a new episode
  int threads = 1;             // torch threads per policy copy
  std::string log;             // JSONL: one line per finished episode (its answers and step times); empty: none
  policy::WsServerOptions server;
};

// Serves until stop_policy_server(); `on_ready` gets the bound port.
void serve_policy(const PolicyServeOptions& options, const std::function<void(int)>& on_ready = {});
void stop_policy_server();

}  // namespace fpc::serve
