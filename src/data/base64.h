// Base64 (OpenSSL's EVP codec): images in JSON bodies (OpenAI data URLs, json_numpy arrays).
#pragma once

#include <cstddef>
#include <string>

namespace fpc {

std::string base64_encode(const std::string& bytes);
// Appends the base64 text of `size` bytes to `out` (no copy of the bytes first).
void base64_append(const void* bytes, std::size_t size, std::string& out);
// Throws std::runtime_error naming `what` on a length that is not a multiple of 4 or a bad character.
std::string base64_decode(const std::string& text, const std::string& what = "base64");

}  // namespace fpc
