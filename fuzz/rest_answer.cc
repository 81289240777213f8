// libFuzzer: a REST policy server's JSON answer (OpenVLA's /act, CogACT's /api/inference) on any
// bytes: only std::runtime_error comes out (a 1,000,000-deep answer crashed fpc eval), and what is
// accepted fits the bounds (rows, columns, values).
#include "policy/rest_answer.h"

#include <cstdint>
#include <stdexcept>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  try {
    const fpc::policy::ActionValues a = fpc::policy::rest_actions(bytes, 16, "policy http://fuzz/act");
    if (a.rows > 16 || a.cols > fpc::policy::kMaxActionColumns || a.values.size() != a.rows * a.cols) __builtin_trap();
  } catch (const std::runtime_error&) {
  }
  return 0;
}
