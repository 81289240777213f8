// libFuzzer: the supervisor's answer parser on any text. An answer that parses renders to text
// that parses again to the same answer.
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "supervisor/answer.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const fpc::LanguageConfig language{};
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const fpc::ParseResult r = fpc::parse_answer(text, language);
  if (r.ok) {
    const std::string again = fpc::render_answer(r.answer, language);
    const fpc::ParseResult r2 = fpc::parse_answer(again, language);
    if (!r2.ok || fpc::render_answer(r2.answer, language) != again) std::abort();
  }
  return 0;
}
