// A word-level tokenizer built from the training instructions and saved with the model: lower
// case, words split at non-letters; ids 0 = <pad>, 1 = <unk>, 2 = <bos>.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <unordered_map>
#include <vector>

namespace fpc::learn {

class Tokenizer {
 public:
  static constexpr int kPad = 0, kUnk = 1, kBos = 2;
  static Tokenizer build(const std::vector<std::string>& texts);
  static Tokenizer from_json(const nlohmann::json& j);
  nlohmann::json to_json() const;
  static std::vector<std::string> words(const std::string& text);
  // Token ids of the text, truncated or padded with <pad> to max_len.
  std::vector<int> encode(const std::string& text, int max_len) const;
  int size() const { return static_cast<int>(vocab_.size()); }

 private:
  std::vector<std::string> vocab_;
  std::unordered_map<std::string, int> ids_;
};

}  // namespace fpc::learn
