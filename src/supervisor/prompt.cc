#include "supervisor/prompt.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>
#include <string_view>
#include <vector>

#include "supervisor/answer.h"

namespace fpc {

std::string_view to_string(GripperEvent event) { return event == GripperEvent::kClose ? "close" : "open"; }

GripperEvent parse_gripper_event(std::string_view name) {
  if (name == "close") return GripperEvent::kClose;
  if (name == "open") return GripperEvent::kOpen;
  throw std::invalid_argument("unknown gripper event '" + std::string(name) + "' (expected close or open)");
}

namespace {

// The order the paper's limitations list the options in (forward/backward first when offered):
// up, down, left, right, clockwise, counterclockwise.
constexpr Direction kListOrder[] = {{Axis::kX, +1}, {Axis::kX, -1}, {Axis::kZ, +1},  {Axis::kZ, -1},
                                    {Axis::kY, +1}, {Axis::kY, -1}, {Axis::kRz, -1}, {Axis::kRz, +1}};

std::string option(Direction d, const DirectionMap& map) {
  return std::string(d.is_rotation() ? "rotate " : "move ") + map.word(d);
}

// "a, b, and c" (the paper's serial comma), "a and b", "a".
std::string join_list(const std::vector<std::string>& items) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) {
    if (i > 0) out += items.size() == 2 ? " and " : (i + 1 == items.size() ? ", and " : ", ");
    out += items[i];
  }
  return out;
}

std::string task_sentence(std::string_view instruction) {
  std::size_t b = 0, e = instruction.size();
  while (b < e && std::isspace(static_cast<unsigned char>(instruction[b]))) ++b;
  while (e > b && (std::isspace(static_cast<unsigned char>(instruction[e - 1])) || instruction[e - 1] == '.')) --e;
  std::string task(instruction.substr(b, e - b));
  if (task.empty()) throw std::invalid_argument("prompt: the instruction is empty");
  task[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(task[0])));
  return task;
}

}  // namespace

std::string build_prompt(std::string_view instruction, GripperEvent event, const LanguageConfig& language,
                         const PromptConfig& config) {
  const DirectionMap& map = language.directions;
  std::string p = "My task is to " + task_sentence(instruction) + ". Should the robot arm " +
                  std::string(to_string(event)) +
                  " its gripper in the next step? If not, please specify the direction and magnitude of the "
                  "gripper's movement and rotation.";

  std::vector<std::string> options, pairs;
  for (const Direction d : kListOrder)
    if (language.allowed.contains(d)) options.push_back(option(d, map));
  for (std::size_t i = 0; i + 1 < std::size(kListOrder); i += 2) {
    const Direction a = kListOrder[i], b = kListOrder[i + 1];
    if (language.allowed.contains(a) && language.allowed.contains(b))
      pairs.push_back(option(a, map) + " or " + option(b, map));
  }
  p += " The direction must be chosen from the following options: " + join_list(options) + ".";
  if (!pairs.empty()) p += " At most one option can be selected from each pair: " + join_list(pairs) + ".";
  if (config.base_frame_note)
    p += " All directions are defined relative to the robot's base frame, not from the camera's perspective.";
  p += " The magnitude should be either large or small. Your response should start with 'Yes' or 'No'. If the "
       "answer is 'No', then include the direction and magnitude of both movement and rotation.";

  if (config.examples) {
    // The paper's three examples, rendered through the answer renderer so they always obey the
    // configured grammar and direction set.
    const AxisDelta examples[] = {{0, 0, 0, 0}, {0, 0.05, 0.2, 0}, {0, 0, -0.2, -0.05}};
    p += " Here are some example responses:";
    int n = 0;
    for (const AxisDelta& delta : examples)
      p += " Example " + std::to_string(++n) + ": " + render_delta(delta, language);
  }
  return p;
}

// The first match of /My task is to (.*?)\. Should the robot arm (close|open) its gripper/ (the
// leftmost start, the shortest task; '.' stops at \n and \r, as in ECMAScript), found without a
// backtracking regex: std::regex recursed once per character and overflowed the stack on a
// 50,000-character instruction. Linear in the prompt: each start's tail is searched up to the end
// of its line only, and a start whose line holds no match rules out every later start on it.
bool parse_prompt(const std::string& prompt, std::string& instruction, GripperEvent& event) {
  static constexpr std::string_view kHead = "My task is to ", kTail = ". Should the robot arm ";
  const std::string_view p(prompt);
  std::size_t start = p.find(kHead);
  while (start != std::string_view::npos) {
    const std::size_t task = start + kHead.size();
    const std::size_t line_end = std::min(p.find_first_of("\n\r", task), p.size());
    const std::string_view line = p.substr(0, line_end);  // the tail is searched within the line only
    for (std::size_t at = line.find(kTail, task); at != std::string_view::npos; at = line.find(kTail, at + 1)) {
      const std::string_view rest = p.substr(at + kTail.size());
      for (const GripperEvent e : {GripperEvent::kClose, GripperEvent::kOpen}) {
        const std::string word = std::string(to_string(e)) + " its gripper";
        if (rest.substr(0, word.size()) == word) {
          instruction.assign(p.substr(task, at - task));
          event = e;
          return true;
        }
      }
    }
    start = p.find(kHead, std::max(start + 1, line_end));
  }
  return false;
}

}  // namespace fpc
