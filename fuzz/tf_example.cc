// libFuzzer: the tf.Example index (gen-data's lazy parser) on any bytes, then every feature read
// as each kind. Bad bytes are a DataError, never a crash.
#include <cstdint>
#include <exception>
#include <string>

#include "data/example.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  fpc::ExampleRecord ex;
  try {
    ex.parse(bytes, "fuzz");
  } catch (const std::exception&) {
    return 0;
  }
  for (const auto key : ex.keys()) {
    for (int kind = 0; kind < 3; ++kind) {
      try {
        if (kind == 0) (void)ex.floats(key);
        if (kind == 1) (void)ex.int64s(key);
        if (kind == 2) (void)ex.bytes(key).size();
      } catch (const std::exception&) {
      }
    }
  }
  return 0;
}
