// The JSON answer of a REST policy server (OpenVLA's /act: a list of D numbers, or a json_numpy
// array; CogACT's /api/inference: a list, or a list of H lists in its chunking mode), read under
// bounds a hostile server cannot get past: nesting at most 64 deep, at most `max_rows` rows and
// 1024 columns (refused before a value is read), and error messages that quote at most a few
// hundred characters of the answer. Apart from the transport (remote_policy.cc), so that a fuzz
// target can run it alone (fuzz/rest_answer.cc).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace fpc::policy {

inline constexpr std::size_t kMaxActionColumns = 1024;

struct ActionValues {
  std::vector<double> values;  // rows x cols, row-major
  std::size_t rows = 0, cols = 0;
};

// A chunk of `rows` x `cols` values against the bounds, checked before its values are read (by
// the openpi client too); std::runtime_error naming `what`.
void check_chunk_shape(std::size_t rows, std::size_t cols, std::size_t max_rows, const std::string& what);

// Throws std::runtime_error naming `what` (the server) for anything but an action answer.
ActionValues rest_actions(const std::string& body, std::size_t max_rows, const std::string& what);

}  // namespace fpc::policy
