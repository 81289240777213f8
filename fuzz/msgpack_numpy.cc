// libFuzzer: the openpi msgpack-numpy decoder on any bytes (errors are exceptions, never crashes).
#include "policy/msgpack_numpy.h"

#include <cstdint>
#include <exception>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    (void)fpc::policy::unpack(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
  } catch (const std::exception&) {
  }
  return 0;
}
