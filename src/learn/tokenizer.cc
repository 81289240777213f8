#include "learn/tokenizer.h"

#include <algorithm>
#include <cctype>
#include <map>

namespace fpc::learn {

std::vector<std::string> Tokenizer::words(const std::string& text) {
  std::vector<std::string> out;
  std::string w;
  for (char c : text) {
    if (std::isalnum(static_cast<unsigned char>(c))) {
      w.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
    } else if (!w.empty()) {
      out.push_back(std::move(w));
      w.clear();
    }
  }
  if (!w.empty()) out.push_back(std::move(w));
  return out;
}

Tokenizer Tokenizer::build(const std::vector<std::string>& texts) {
  std::map<std::string, int> counts;  // sorted: the vocabulary order is deterministic
  for (const auto& t : texts)
    for (const auto& w : words(t)) counts[w]++;
  Tokenizer tok;
  tok.vocab_ = {"<pad>", "<unk>", "<bos>"};
  for (const auto& [w, n] : counts) tok.vocab_.push_back(w);
  for (int i = 0; i < static_cast<int>(tok.vocab_.size()); ++i) tok.ids_[tok.vocab_[i]] = i;
  return tok;
}

Tokenizer Tokenizer::from_json(const nlohmann::json& j) {
  Tokenizer tok;
  tok.vocab_ = j.at("vocab").get<std::vector<std::string>>();
  for (int i = 0; i < static_cast<int>(tok.vocab_.size()); ++i) tok.ids_[tok.vocab_[i]] = i;
  return tok;
}

nlohmann::json Tokenizer::to_json() const { return {{"type", "word"}, {"lowercase", true}, {"vocab", vocab_}}; }

std::vector<int> Tokenizer::encode(const std::string& text, int max_len) const {
  std::vector<int> ids;
  for (const auto& w : words(text)) {
    if (static_cast<int>(ids.size()) == max_len) break;
    const auto it = ids_.find(w);
    ids.push_back(it == ids_.end() ? kUnk : it->second);
  }
  ids.resize(max_len, kPad);
  return ids;
}

}  // namespace fpc::learn
