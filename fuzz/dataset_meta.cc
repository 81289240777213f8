// libFuzzer: the metadata gen-data trusts least, on any bytes: a dataset spec, dataset_info.json
// and features.json (each beside a valid other). Only a DataError may come out (an error naming
// the file); any other exception, a crash or a stack overflow aborts the fuzzer.
#include <cstdint>
#include <string>

#include "core/error.h"
#include "data/dataset_spec.h"
#include "data/rlds.h"

namespace {

const std::string kInfo =
    R"({"name": "bridge_dataset", "version": "1.0.0", "fileFormat": "tfrecord",
        "splits": [{"name": "train", "shardLengths": ["25"], "numBytes": "3475142"}]})";

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    (void)fpc::parse_dataset_spec(text, "fuzz spec");
  } catch (const fpc::DataError&) {
  }
  try {
    (void)fpc::parse_rlds_info("/fuzz/1.0.0", text, nullptr);
  } catch (const fpc::DataError&) {
  }
  try {
    const fpc::RldsInfo info = fpc::parse_rlds_info("/fuzz/1.0.0", kInfo, &text);
    for (const auto& f : info.features)
      for (auto d : f.shape)
        if (d < -1) __builtin_trap();
  } catch (const fpc::DataError&) {
  }
  return 0;
}
