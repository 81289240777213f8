// The supervisor prompt P_t (paper Sec. 3.4, Table 2): task requirements (the instruction and
// the close/open question), answer limitations (the allowed directions and the grammar) and
// example samples (switchable off: the paper's "w/o example samples" ablation).
#pragma once

#include <string>
#include <string_view>

#include "supervisor/language.h"

namespace fpc {

enum class GripperEvent { kClose, kOpen };
std::string_view to_string(GripperEvent event);           // "close" / "open"
GripperEvent parse_gripper_event(std::string_view name);  // throws std::invalid_argument

struct PromptConfig {
  bool examples = true;         // include the example samples part
  bool base_frame_note = true;  // say that directions are in the robot's base frame (paper Sec. 3.4)
};

std::string build_prompt(std::string_view instruction, GripperEvent event, const LanguageConfig& language,
                         const PromptConfig& config = {});
// The instruction and the event, read back from a prompt's first sentence ("My task is to X.
// Should the robot arm close its gripper..."); false for a prompt fpc did not write.
bool parse_prompt(const std::string& prompt, std::string& instruction, GripperEvent& event);

}  // namespace fpc
