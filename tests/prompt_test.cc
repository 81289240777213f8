#include "supervisor/prompt.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace fpc
