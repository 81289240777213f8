// libFuzzer: the openpi msgpack-numpy decoder on any bytes (errors are exceptions, never crashes),
// and every array it accepts: its size is the product of its shape (a product that wraps is
// refused: one crashed fpc serve), its bytes fill it, and reading it as numbers throws or fits.
#include "policy/msgpack_numpy.h"

#include <cstdint>
#include <exception>
#include <stdexcept>
#include <string>

namespace {

void check(const fpc::policy::Value& v) {
  using Kind = fpc::policy::Value::Kind;
  if (v.kind == Kind::kNdArray) {
    const std::size_t n = v.array.size();  // must not throw: the decoder checked it
    if (v.array.data.size() != n * fpc::policy::dtype_width(v.array.dtype)) __builtin_trap();
    try {
      if (v.array.to_doubles("fuzz").size() != n) __builtin_trap();
    } catch (const std::runtime_error&) {  // a dtype that is not a number
    }
  }
  for (const auto& x : v.items) check(x);
  for (const auto& [k, x] : v.map) check(x);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fpc::policy::Value v;
  try {
    v = fpc::policy::unpack(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
  } catch (const std::exception&) {
    return 0;
  }
  check(v);
  return 0;
}
