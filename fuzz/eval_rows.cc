// libFuzzer: a row of a shard's episodes.jsonl, as `fpc eval merge` reads it, on any bytes: only
// std::runtime_error comes out, and a row that is accepted names a contact sheet inside sheets/
// (no separator, no "..": a shard's "config": "../../../esc/" once wrote outside --out).
#include "runtime/eval_rows.h"

#include <cstdint>
#include <stdexcept>
#include <string>

#include "core/json_limits.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const nlohmann::json header = {{"config_order", {"fpc", "no-supervisor", "fpc+oracle", "latest"}},
                                        {"options", {{"tasks", {"drawer", "pick_place", "stack"}}, {"trials", 24}}}};
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  nlohmann::json row;
  try {
    row = fpc::parse_json_bounded(bytes, "fuzz");
    fpc::runtime::check_episode_row(row, header, "fuzz line 1");
  } catch (const std::runtime_error&) {
    return 0;
  }
  const std::string file = fpc::runtime::sheet_file(row);
  if (file.rfind("sheets/", 0) != 0 || file.find('/', 7) != std::string::npos || file.find("..") != std::string::npos)
    __builtin_trap();
  return 0;
}
