#include "supervisor/prompt.h"

#include <gtest/gtest.h>

#include <random>
#include <regex>
#include <string>
#include <vector>

#include "supervisor/answer.h"

namespace fpc {
namespace {

// Paper Table 2, verbatim (LaTeX quotes `Yes' written as 'Yes').
const char* kTable2 =
    "My task is to pick rxbar chocolate from bottom drawer and place on counter. Should the robot arm close its "
    "gripper in the next step? If not, please specify the direction and magnitude of the gripper's movement and "
    "rotation. The direction must be chosen from the following options: move up, move down, move left, move right, "
    "rotate clockwise, and rotate counterclockwise. At most one option can be selected from each pair: move up or "
    "move down, move left or move right, and rotate clockwise or rotate counterclockwise. The magnitude should be "
    "either large or small. Your response should start with 'Yes' or 'No'. If the answer is 'No', then include the "
    "direction and magnitude of both movement and rotation. Here are some example responses: Example 1: Yes. "
    "Example 2: No. Move up. Large. Move left. Small. Example 3: No. Move down. Large. Rotate clockwise. Small.";

TEST(Prompt, ReproducesTable2WithThePapersOptions) {
  LanguageConfig paper;
  paper.allowed = DirectionSet::paper();
  paper.clause_order = parse_clause_order("x,z,y,rz");
  PromptConfig config;
  config.base_frame_note = false;
  EXPECT_EQ(build_prompt("Pick rxbar chocolate from bottom drawer and place on counter.", GripperEvent::kClose, paper,
                         config),
            kTable2);
}

TEST(Prompt, DefaultOffersForwardAndBackward) {
  const std::string p = build_prompt("put the spoon on the towel", GripperEvent::kOpen, LanguageConfig{});
  EXPECT_NE(p.find("Should the robot arm open its gripper in the next step?"), std::string::npos);
  EXPECT_NE(p.find("options: move forward, move backward, move up, move down, move left, move right, rotate "
                   "clockwise, and rotate counterclockwise."),
            std::string::npos)
      << p;
  EXPECT_NE(p.find("each pair: move forward or move backward, move up or move down, move left or move right, and "
                   "rotate clockwise or rotate counterclockwise."),
            std::string::npos)
      << p;
  EXPECT_NE(p.find("robot's base frame"), std::string::npos);
  EXPECT_NE(p.find("Example 2: No. Move left. Small. Move up. Large."), std::string::npos) << p;
}

TEST(Prompt, NoExamplesAblationDropsTheThirdPart) {
  PromptConfig config;
  config.examples = false;
  const std::string p = build_prompt("stack the cube", GripperEvent::kClose, LanguageConfig{}, config);
  EXPECT_EQ(p.find("Example"), std::string::npos);
  const std::string ending = "include the direction and magnitude of both movement and rotation.";
  ASSERT_GE(p.size(), ending.size());
  EXPECT_EQ(p.substr(p.size() - ending.size()), ending);
}

TEST(Prompt, CustomDirectionSetListsOnlyItsOptions) {
  LanguageConfig lang;
  lang.allowed = DirectionSet::parse("up,down,clockwise", lang.directions);
  const std::string p = build_prompt("lift it", GripperEvent::kClose, lang);
  EXPECT_NE(p.find("options: move up, move down, and rotate clockwise."), std::string::npos) << p;
  EXPECT_NE(p.find("each pair: move up or move down."), std::string::npos) << p;
  EXPECT_EQ(p.find("left"), std::string::npos);
  // Examples use only allowed directions, and every example parses under the same config.
  EXPECT_NE(p.find("Example 2: No. Move up. Large."), std::string::npos) << p;
}

TEST(Prompt, ExamplesParseUnderTheirOwnConfig) {
  const LanguageConfig lang;
  for (const char* ex :
       {"Yes.", "No. Move left. Small. Move up. Large.", "No. Move down. Large. Rotate clockwise. Small."})
    EXPECT_TRUE(parse_answer(ex, lang).ok) << ex;
}

TEST(Prompt, InstructionIsTidiedAndRequired) {
  const std::string p = build_prompt("  Put the eggplant in the basket.  ", GripperEvent::kClose, LanguageConfig{});
  EXPECT_EQ(p.rfind("My task is to put the eggplant in the basket. Should", 0), 0u) << p;
  EXPECT_THROW(build_prompt(" . ", GripperEvent::kClose, LanguageConfig{}), std::invalid_argument);
  EXPECT_THROW(parse_gripper_event("grasp"), std::invalid_argument);
}

// The regex parse_prompt used to be (it overflowed the stack on long prompts): the reference for
// short ones.
bool regex_parse(const std::string& prompt, std::string& instruction, GripperEvent& event) {
  static const std::regex re(R"(My task is to (.*?)\. Should the robot arm (close|open) its gripper)");
  std::smatch m;
  if (!std::regex_search(prompt, m, re)) return false;
  instruction = m[1];
  event = m[2] == "close" ? GripperEvent::kClose : GripperEvent::kOpen;
  return true;
}

TEST(Prompt, ParsesBackItsInstructionAndEvent) {
  std::string instruction;
  GripperEvent event = GripperEvent::kClose;
  ASSERT_TRUE(parse_prompt(kTable2, instruction, event));
  EXPECT_EQ(instruction, "pick rxbar chocolate from bottom drawer and place on counter");
  EXPECT_EQ(event, GripperEvent::kClose);
  const std::string p = build_prompt("Open the drawer. Then stop.", GripperEvent::kOpen, LanguageConfig{});
  ASSERT_TRUE(parse_prompt(p, instruction, event));
  EXPECT_EQ(instruction, "open the drawer. Then stop");
  EXPECT_EQ(event, GripperEvent::kOpen);
  EXPECT_FALSE(parse_prompt("Should the robot arm close its gripper?", instruction, event));
  EXPECT_FALSE(parse_prompt("My task is to a\nb. Should the robot arm close its gripper", instruction, event));
}

TEST(Prompt, LongAndAdversarialPromptsParseInLinearTime) {
  std::string instruction;
  GripperEvent event = GripperEvent::kClose;
  // 50,000 characters overflowed std::regex's recursion; 5,000,000 now parse.
  for (std::size_t n : {50000u, 5000000u}) {
    const std::string task(n, 'x');
    ASSERT_TRUE(parse_prompt("My task is to " + task + ". Should the robot arm open its gripper?", instruction, event));
    EXPECT_EQ(instruction.size(), n);
    EXPECT_EQ(event, GripperEvent::kOpen);
  }
  // Many starts and near-miss tails, no match: each start must not rescan the rest.
  std::string hostile;
  while (hostile.size() < 2000000) hostile += "My task is to . Should the robot arm grab its gripper";
  EXPECT_FALSE(parse_prompt(hostile, instruction, event));
  EXPECT_TRUE(parse_prompt(hostile + ". Should the robot arm close its gripper", instruction, event));
  EXPECT_EQ(instruction.size(), hostile.size() - 14);
  // Many lines, each a start without a tail: no start may search past its own line.
  std::string lines;
  while (lines.size() < 2000000) lines += "My task is to x\n";
  EXPECT_FALSE(parse_prompt(lines, instruction, event));
  EXPECT_TRUE(parse_prompt(lines + "My task is to y. Should the robot arm close its gripper", instruction, event));
  EXPECT_EQ(instruction, "y");
}

TEST(Prompt, ParseAgreesWithTheRegexItReplaced) {
  std::mt19937 rng(7);
  const std::vector<std::string> pieces = {"My task is to ",
                                           ". Should the robot arm ",
                                           "close its gripper",
                                           "open its gripper",
                                           "x",
                                           ".",
                                           " ",
                                           "\n",
                                           "\r",
                                           "My task",
                                           "close",
                                           "gripper"};
  for (int i = 0; i < 20000; ++i) {
    std::string p;
    for (int k = static_cast<int>(rng() % 8); k >= 0; --k) p += pieces[rng() % pieces.size()];
    std::string a, b;
    GripperEvent ea = GripperEvent::kClose, eb = GripperEvent::kClose;
    const bool ra = parse_prompt(p, a, ea), rb = regex_parse(p, b, eb);
    ASSERT_EQ(ra, rb) << p;
    if (ra) {
      ASSERT_EQ(a, b) << p;
      ASSERT_EQ(ea, eb) << p;
    }
  }
}

}  // namespace
}  // namespace fpc
