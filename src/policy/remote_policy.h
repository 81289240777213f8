// Remote VLA policies as PolicyBackends (fpc as a client), each speaking its server's own protocol:
//   ws://HOST:PORT                    openpi's websocket policy server (msgpack-numpy; pi0, pi0-FAST,
//                                     or `fpc serve`): metadata frame on connect, one observation ->
//                                     {"actions": [H, D]}, error text frames, Authorization: Api-Key
//   http://HOST:PORT/act              OpenVLA's REST server (json_numpy image, one action back)
//   http://HOST:PORT/api/inference    CogACT's REST server (multipart images + json; one action, or a
//                                     chunk in its chunking mode)
// The PolicySpec converts observations and actions at this edge; nothing past it sees the model's
// conventions. Every call has a total deadline per attempt, a response size cap, and retries with
// backoff; a server that cannot answer raises learn::PolicyUnavailable (the controller's
// policy-failure rule), a protocol violation a clear std::runtime_error.
#pragma once

#include <cstddef>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "learn/learn_api.h"
#include "policy/msgpack_numpy.h"
#include "policy/policy_spec.h"

namespace fpc::policy {

struct RemoteOptions {
  std::string spec = "auto";  // a preset or JSON file; auto: the server's own (fpc serve) or the URL's usual model
  double timeout_s = 10.0;    // total deadline of one attempt: connect, send and the whole answer
  int retries = 1;            // further attempts after a failed one
  double backoff_s = 0.25;    // wait before the first retry, doubled after each
  std::string api_key_env = "FPC_POLICY_API_KEY";  // read at construction; unset or empty: no header
  std::size_t max_response_bytes = 64u << 20;
  // OpenVLA: the dataset statistics its server un-normalises with (overrides the spec's
  // "extra"; e.g. bridge_orig, fractal20220817_data, libero_spatial_no_noops).
  std::string unnorm_key;
};

// True for ws://, wss://, http:// and https:// policies.
bool is_remote_policy(const std::string& policy);

// Connects (openpi: waits for the metadata frame within the timeout) and returns the backend.
std::unique_ptr<learn::PolicyBackend> make_remote_policy(const std::string& url, const RemoteOptions& options);

// The openpi request for one observation (what the websocket client sends), and the chunk of an
// openpi response, both under `spec`; exposed for `fpc serve` and the tests.
Value encode_openpi_observation(const PolicySpec& spec, const learn::PolicyObservation& observation,
                                std::uint64_t seed);
std::vector<Action> decode_actions(const PolicySpec& spec, const std::vector<double>& values, std::size_t rows,
                                   std::size_t cols, const std::array<double, 7>& state, const std::string& what);

// Value <-> JSON (msgpack-numpy arrays become {"dtype", "shape"} summaries in JSON).
nlohmann::json to_json(const Value& v);
Value from_json(const nlohmann::json& j);

}  // namespace fpc::policy
