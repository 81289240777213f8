#include "data/base64.h"

#include <openssl/evp.h>

#include <stdexcept>

namespace fpc {

void base64_append(const void* bytes, std::size_t size, std::string& out) {
  const std::size_t at = out.size();
  out.resize(at + 4 * ((size + 2) / 3) + 1);
  const int n = EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data() + at),
                                static_cast<const unsigned char*>(bytes), static_cast<int>(size));
  out.resize(at + static_cast<std::size_t>(n));
}

std::string base64_encode(const std::string& bytes) {
  std::string out;
  base64_append(bytes.data(), bytes.size(), out);
  return out;
}

std::string base64_decode(const std::string& text, const std::string& what) {
  if (text.size() % 4 != 0) throw std::runtime_error(what + ": length is not a multiple of 4");
  std::string out(3 * (text.size() / 4), '\0');
  const int n = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                                reinterpret_cast<const unsigned char*>(text.data()), static_cast<int>(text.size()));
  if (n < 0) throw std::runtime_error(what + ": invalid characters");
  std::size_t pad = 0;
  if (!text.empty() && text.back() == '=') pad = text.size() >= 2 && text[text.size() - 2] == '=' ? 2 : 1;
  out.resize(static_cast<std::size_t>(n) - pad);
  return out;
}

}  // namespace fpc
