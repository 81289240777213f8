// JSON that comes from a peer (a policy server's answer, a chat completion, a shard's
// episodes.jsonl) is parsed with a depth bound, and only ever printed in brief: nlohmann's parser
// takes any depth, but its dump() and a few of its visitors recurse once per level, so a 2 MB
// answer nested 1,000,000 deep overflowed the stack while fpc built an error message.
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace fpc {

inline constexpr int kMaxJsonDepth = 64;

// The deepest nesting of arrays and objects in `text` (strings skipped), counting at most to
// `limit` + 1; linear, no recursion.
int json_depth(std::string_view text, int limit = kMaxJsonDepth);

// Parses `text`; std::runtime_error naming `what` when it is not JSON or nests deeper than
// `max_depth` (the error quotes at most 200 characters of the text).
nlohmann::json parse_json_bounded(std::string_view text, const std::string& what, int max_depth = kMaxJsonDepth);
// The same, keeping the objects' key order (a LeRobot info.json's features, in their order).
nlohmann::ordered_json parse_ordered_json_bounded(std::string_view text, const std::string& what,
                                                  int max_depth = kMaxJsonDepth);

// A value as an error message may quote it: a scalar's JSON, or "a list of N values" / "an object
// with keys a, b, ...", never more than about `max_chars` characters.
std::string json_brief(const nlohmann::json& j, std::size_t max_chars = 200);

}  // namespace fpc
