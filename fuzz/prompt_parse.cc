// libFuzzer: the prompt parser (the embedded supervisor reads its instruction and gripper event
// back from the prompt) on any bytes, long and adversarial: it must never crash (std::regex
// overflowed the stack at 50,000 characters), a parsed instruction is a piece of the prompt, and
// every prompt build_prompt makes of a one-line instruction parses back.
#include <cstdint>
#include <stdexcept>
#include <string>

#include "supervisor/language.h"
#include "supervisor/prompt.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  std::string instruction;
  fpc::GripperEvent event = fpc::GripperEvent::kClose;
  if (fpc::parse_prompt(bytes, instruction, event) && bytes.find(instruction) == std::string::npos) __builtin_trap();
  if (bytes.find_first_of("\n\r") != std::string::npos) return 0;
  static const fpc::LanguageConfig language;
  std::string prompt;
  try {
    prompt = fpc::build_prompt(bytes, fpc::GripperEvent::kOpen, language);
  } catch (const std::invalid_argument&) {
    return 0;  // an empty instruction
  }
  if (!fpc::parse_prompt(prompt, instruction, event)) __builtin_trap();
  return 0;
}
