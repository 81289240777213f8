// preview.svg of a gen-data output: a contact sheet of the first keyframe windows (each frame
// with its answer, the keyframe outlined) and a bar chart of the answer distribution. The JPEGs
// are embedded, so the file stands alone in any browser.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace fpc {

// Reads OUT/fpc_failure.jsonl and its images, writes OUT/preview.svg atomically.
void write_failure_preview(const std::string& out_dir, int max_windows = 12);

}  // namespace fpc
