// The answer grammar: rendering (paper Sec. 3.4 text mapping) and parsing sloppy model output.
#include "supervisor/answer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "supervisor/correction.h"

namespace fpc {
namespace {

const LanguageConfig kDefault;

TEST(Render, ThresholdsFollowTheTextMapping) {
  // None if |d| <= 0.01, Small if 0.01 < |d| <= 0.1, Large if |d| > 0.1.
  EXPECT_EQ(render_delta({0, 0, 0, 0}, kDefault), "Yes.");
  EXPECT_EQ(render_delta({0.01, -0.01, 0.01, -0.01}, kDefault), "Yes.");
  EXPECT_EQ(render_delta({0, 0, 0.0100001, 0}, kDefault), "No. Move up. Small.");
  EXPECT_EQ(render_delta({0, 0, 0.1, 0}, kDefault), "No. Move up. Small.");
  EXPECT_EQ(render_delta({0, 0, 0.1000001, 0}, kDefault), "No. Move up. Large.");
  EXPECT_EQ(render_delta({0, 0, -0.5, 0}, kDefault), "No. Move down. Large.");
}

TEST(Render, Table1DirectionsInAxisOrder) {
  EXPECT_EQ(render_delta({0.05, 0, 0, 0}, kDefault), "No. Move forward. Small.");
  EXPECT_EQ(render_delta({-0.05, 0, 0, 0}, kDefault), "No. Move backward. Small.");
  EXPECT_EQ(render_delta({0, 0.05, 0, 0}, kDefault), "No. Move left. Small.");
  EXPECT_EQ(render_delta({0, -0.05, 0, 0}, kDefault), "No. Move right. Small.");
  EXPECT_EQ(render_delta({0, 0, 0, 0.05}, kDefault), "No. Rotate counterclockwise. Small.");
  EXPECT_EQ(render_delta({0, 0, 0, -0.5}, kDefault), "No. Rotate clockwise. Large.");
  EXPECT_EQ(render_delta({0.2, -0.05, 0.3, -0.02}, kDefault),
            "No. Move forward. Large. Move right. Small. Move up. Large. Rotate clockwise. Small.");
}

TEST(Render, ClauseOrderIsConfigurable) {
  LanguageConfig z_first;
  z_first.clause_order = parse_clause_order("x,z,y,rz");
  EXPECT_EQ(render_delta({0, 0.05, 0.2, 0}, kDefault), "No. Move left. Small. Move up. Large.");
  EXPECT_EQ(render_delta({0, 0.05, 0.2, 0}, z_first), "No. Move up. Large. Move left. Small.");
  EXPECT_THROW(parse_clause_order("x,y,z"), std::invalid_argument);
  EXPECT_THROW(parse_clause_order("x,y,y,rz"), std::invalid_argument);
}

TEST(Render, DisallowedDirectionsGetNoClauseButStayFailures) {
  // The paper's prompt offers no "forward": a frame 0.5 m off forward is still a failure, a bare
  // "No." (it was "Yes." once: a failure labelled as success).
  LanguageConfig paper;
  paper.allowed = DirectionSet::paper();
  EXPECT_EQ(render_delta({0.5, 0, 0, 0}, paper), "No.");
  EXPECT_EQ(render_delta({0.2, 0, 0, 0}, paper), "No.");
  EXPECT_EQ(render_delta({0.5, 0, -0.5, 0}, paper), "No. Move down. Large.");
  EXPECT_EQ(render_delta({0.005, 0, 0, 0}, paper), "Yes.");  // under delta_small on every axis
  const Answer bare = classify_delta({0.2, 0, 0, 0}, paper);
  EXPECT_FALSE(bare.approve);
  EXPECT_FALSE(bare.has_correction());
  EXPECT_EQ(render_delta({0.2, 0, 0, 0}, LanguageConfig{}), "No. Move forward. Large.");
}

TEST(Render, EmbodimentOverridesTheWords) {
  // A robot whose +y points right swaps the Table 1 words.
  LanguageConfig swapped;
  swapped.directions =
      DirectionMap({"forward", "backward", "right", "left", "up", "down", "counterclockwise", "clockwise"});
  EXPECT_EQ(render_delta({0, 0.5, 0, 0}, swapped), "No. Move right. Large.");
  EXPECT_THROW(DirectionMap({"forward", "forward", "right", "left", "up", "down", "ccw", "cw"}), std::invalid_argument);
  LanguageConfig mirrored;
  EXPECT_THROW(mirrored.directions.set_word({Axis::kY, +1}, "up"), std::invalid_argument);
  mirrored.directions.set_word({Axis::kY, +1}, "port");
  mirrored.directions.set_word({Axis::kY, -1}, "starboard");
  EXPECT_EQ(render_delta({0, 0.5, 0, 0}, mirrored), "No. Move port. Large.");
  const ParseResult r = parse_answer("No. Move starboard. Small.", mirrored);
  ASSERT_TRUE(r.ok) << r.error;
  EXPECT_EQ(r.answer.axes[1].sign, -1);
  EXPECT_FALSE(parse_answer("No. Move left. Small.", mirrored).ok);
}

TEST(Render, RejectsNonFiniteDeltas) {
  EXPECT_THROW(render_delta({0, std::nan(""), 0, 0}, kDefault), std::invalid_argument);
}

TEST(RoundTrip, EveryDeltaClassRendersThenParsesBack) {
  // Each axis: none, +small, +large, -small, -large: 5^4 = 625 classes.
  const double values[] = {0.0, 0.05, 0.5, -0.05, -0.5};
  int checked = 0;
  for (int code = 0; code < 625; ++code) {
    AxisDelta d;
    for (int i = 0, c = code; i < kAxes; ++i, c /= 5) d[i] = values[c % 5];
    const Answer want = classify_delta(d, kDefault);
    const std::string text = render_answer(want, kDefault);
    const ParseResult got = parse_answer(text, kDefault);
    ASSERT_TRUE(got.ok) << text << ": " << got.error;
    EXPECT_EQ(got.answer, want) << text;
    ++checked;
  }
  EXPECT_EQ(checked, 625);
}

struct Valid {
  const char* text;
  bool approve;
  AxisDelta delta;  // from the default correction steps (0.01 / 0.1)
};

// Sloppy but valid answers, as real VLMs write them.
const Valid kValid[] = {
    {"Yes.", true, {0, 0, 0, 0}},
    {"Yes", true, {0, 0, 0, 0}},
    {"yes", true, {0, 0, 0, 0}},
    {"YES.", true, {0, 0, 0, 0}},
    {"  Yes.  ", true, {0, 0, 0, 0}},
    {"\nYes.\n", true, {0, 0, 0, 0}},
    {"Yes..", true, {0, 0, 0, 0}},
    {"Yes, the gripper should close now.", true, {0, 0, 0, 0}},
    {"Yes. The gripper is well aligned with the object.", true, {0, 0, 0, 0}},
    {"Yes!", true, {0, 0, 0, 0}},
    {"Yes, move on.", true, {0, 0, 0, 0}},
    {"No.", false, {0, 0, 0, 0}},
    {"no", false, {0, 0, 0, 0}},
    {"No. Move up. Large.", false, {0, 0, 0.1, 0}},
    {"No. Move up. Large. Move left. Small.", false, {0, 0.01, 0.1, 0}},
    {"No. Move down. Large. Rotate clockwise. Small.", false, {0, 0, -0.1, -0.01}},
    {"no. move up. large.", false, {0, 0, 0.1, 0}},
    {"NO. MOVE DOWN. SMALL.", false, {0, 0, -0.01, 0}},
    {"No.  Move   up.   Large.", false, {0, 0, 0.1, 0}},
    {"No.\nMove up.\nLarge.", false, {0, 0, 0.1, 0}},
    {"No\nMove up\nLarge\n", false, {0, 0, 0.1, 0}},
    {"No Move up Large", false, {0, 0, 0.1, 0}},
    {"No. Move up Large", false, {0, 0, 0.1, 0}},
    {"No.. Move up.. Large..", false, {0, 0, 0.1, 0}},
    {"No.Move up.Large.", false, {0, 0, 0.1, 0}},
    {"No, move up, large.", false, {0, 0, 0.1, 0}},
    {"No; move up: large", false, {0, 0, 0.1, 0}},
    {"No. Move left. Small. Move up. Large.", false, {0, 0.01, 0.1, 0}},
    {"No. Rotate clockwise. Small. Move down. Large.", false, {0, 0, -0.1, -0.01}},
    {"No. Move right. Large.", false, {0, -0.1, 0, 0}},
    {"No. Move forward. Small.", false, {0.01, 0, 0, 0}},
    {"No. Move backward. Large.", false, {-0.1, 0, 0, 0}},
    {"No. Rotate counterclockwise. Large.", false, {0, 0, 0, 0.1}},
    {"No. Rotate counter-clockwise. Small.", false, {0, 0, 0, 0.01}},
    {"No. Rotate counter clockwise. Small.", false, {0, 0, 0, 0.01}},
    {"No. Rotate Counter-Clockwise. Large.", false, {0, 0, 0, 0.1}},
    {"No. Rotate clockwise. Large.", false, {0, 0, 0, -0.1}},
    {"No, the gripper is too high. Move down. Small.", false, {0, 0, -0.01, 0}},
    {"No. The gripper should first move down. Large.", false, {0, 0, -0.1, 0}},
    {"No. Move forward. Large. Move right. Small. Move up. Large. Rotate clockwise. Small.",
     false,
     {0.1, -0.01, 0.1, -0.01}},
    {"No. Move up. Large. Move left. Small. Rotate counterclockwise. Small.", false, {0, 0.01, 0.1, 0.01}},
    {"\tNo.\tMove\tup.\tLarge.", false, {0, 0, 0.1, 0}},
    {"No.\r\nMove up.\r\nLarge.\r\n", false, {0, 0, 0.1, 0}},
    {"No. Move UP. large. move LEFT. SMALL.", false, {0, 0.01, 0.1, 0}},
    {"No - move up - large", false, {0, 0, 0.1, 0}},
    {"\"No. Move up. Large.\"", false, {0, 0, 0.1, 0}},
    {"No. Move up. Large. That should align it.", false, {0, 0, 0.1, 0}},
    {"No!\nMove down.\nSmall!", false, {0, 0, -0.01, 0}},
};

TEST(Parse, AcceptsSloppyButValidAnswers) {
  ASSERT_GE(std::size(kValid), 40u);
  for (const Valid& v : kValid) {
    const ParseResult r = parse_answer(v.text, kDefault);
    ASSERT_TRUE(r.ok) << "'" << v.text << "': " << r.error;
    EXPECT_EQ(r.answer.approve, v.approve) << v.text;
    const AxisDelta d = correction_delta(r.answer, CorrectionConfig{});
    for (int i = 0; i < kAxes; ++i) EXPECT_DOUBLE_EQ(d[i], v.delta[i]) << "'" << v.text << "' axis " << i;
  }
}

struct Invalid {
  const char* text;
  const char* reason;  // a fragment the error must contain
};

const Invalid kInvalid[] = {
    {"", "empty"},
    {"   \n\t ", "empty"},
    {"...", "empty"},
    {"Maybe.", "start with 'Yes' or 'No'"},
    {"Move up. Large.", "start with 'Yes' or 'No'"},
    {"Answer: Yes.", "start with 'Yes' or 'No'"},
    {"Yesterday.", "start with 'Yes' or 'No'"},
    {"None.", "start with 'Yes' or 'No'"},
    {"No. Move up. Large. Move down. Small.", "two clauses on axis z"},
    {"No. Move up. Large. Move up. Large.", "two clauses on axis z"},
    {"No. Move left. Small. Move right. Small.", "two clauses on axis y"},
    {"No. Rotate clockwise. Small. Rotate counterclockwise. Large.", "two clauses on axis rz"},
    {"No. Move upward. Large.", "unknown direction 'upward'"},
    {"No. Move sideways. Small.", "unknown direction 'sideways'"},
    {"No. Move north. Small.", "unknown direction 'north'"},
    {"No. Rotate anticlockwise. Small.", "unknown direction 'anticlockwise'"},
    {"No. Move up.", "missing magnitude"},
    {"No. Move up. Medium.", "missing magnitude"},
    {"No. Move up. Very large.", "missing magnitude"},
    {"No. Move up. Large. Move left.", "missing magnitude"},
    {"No. Move", "without a direction"},
    {"No. Move clockwise. Small.", "is a rotation"},
    {"No. Rotate up. Small.", "is not a rotation"},
    {"No. Up. Large.", "without 'Move' or 'Rotate'"},
    {"No. Move up. Large. Left. Small.", "without 'Move' or 'Rotate'"},
    {"Yes. Move up. Large.", "'Yes' followed by a correction"},
    {"No. Move 0.05 up.", "unknown direction '0'"},
};

TEST(Parse, RejectsInvalidAnswersWithAReason) {
  ASSERT_GE(std::size(kInvalid), 20u);
  for (const Invalid& v : kInvalid) {
    const ParseResult r = parse_answer(v.text, kDefault);
    EXPECT_FALSE(r.ok) << "accepted '" << v.text << "'";
    EXPECT_NE(r.error.find(v.reason), std::string::npos) << "'" << v.text << "' gave: " << r.error;
  }
}

TEST(Parse, OnlyDirectionsThePromptAllows) {
  LanguageConfig paper;
  paper.allowed = DirectionSet::paper();
  const ParseResult r = parse_answer("No. Move forward. Small.", paper);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error.find("not among the directions the prompt allows"), std::string::npos) << r.error;
  EXPECT_TRUE(parse_answer("No. Move up. Small.", paper).ok);
}

TEST(Parse, NeverCrashesOnArbitraryBytes) {
  std::string junk;
  unsigned state = 12345;
  for (int n = 0; n < 2000; ++n) {
    state = state * 1103515245u + 12345u;
    junk.push_back(static_cast<char>(state >> 16));
    const std::vector<std::string> words = {"No ", "move ", "up ", "large ", "rotate ", "counter ", "clockwise "};
    if (n % 7 == 0) junk += words[(state >> 8) % words.size()];
    (void)parse_answer(junk, kDefault);
  }
  SUCCEED();
}

TEST(DirectionSet, ParsesPresetsAndLists) {
  const DirectionMap map;
  EXPECT_EQ(DirectionSet::parse("full", map), DirectionSet::full());
  EXPECT_EQ(DirectionSet::parse("paper", map), DirectionSet::paper());
  const DirectionSet s = DirectionSet::parse("up,down,counter-clockwise", map);
  EXPECT_TRUE(s.contains({Axis::kZ, +1}));
  EXPECT_TRUE(s.contains({Axis::kRz, +1}));
  EXPECT_FALSE(s.contains({Axis::kRz, -1}));
  EXPECT_THROW(DirectionSet::parse("up,sideways", map), std::invalid_argument);
}

}  // namespace
}  // namespace fpc
