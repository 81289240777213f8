#include "supervisor/correction.h"

#include <gtest/gtest.h>

#include "supervisor/trigger.h"

namespace fpc {
namespace {

TEST(Correction, AddsTheParsedStepsToTheFusedAction) {
  // Algorithm 2: a' = a_hat + [dx, dy, dz, 0, 0, drz, 0].
  const ParseResult r =
      parse_answer("No. Move up. Large. Move left. Small. Rotate clockwise. Small.", LanguageConfig{});
  ASSERT_TRUE(r.ok) << r.error;
  Action fused;
  fused.v = {0.001, 0.002, 0.003, 0.1, 0.2, 0.3, 1.0};
  const Action a = apply_correction(fused, r.answer, CorrectionConfig{});
  const Action want{{0.001, 0.012, 0.103, 0.1, 0.2, 0.29, 1.0}};
  for (int i = 0; i < kActionDim; ++i) EXPECT_DOUBLE_EQ(a[i], want[i]) << i;
}

TEST(Correction, StepSizesAreConfigurable) {
  const ParseResult r = parse_answer("No. Move backward. Large. Move down. Small.", LanguageConfig{});
  ASSERT_TRUE(r.ok);
  const AxisDelta d = correction_delta(r.answer, CorrectionConfig{0.02, 0.05});
  EXPECT_DOUBLE_EQ(d[0], -0.05);
  EXPECT_DOUBLE_EQ(d[2], -0.02);
  EXPECT_THROW((CorrectionConfig{-1, 0.1}).validate(), std::invalid_argument);
}

TEST(Correction, ApprovalAndBareNoChangeNothing) {
  for (const char* text : {"Yes.", "No."}) {
    const ParseResult r = parse_answer(text, LanguageConfig{});
    ASSERT_TRUE(r.ok);
    const Action c = correction_action(r.answer, CorrectionConfig{});
    for (int i = 0; i < kActionDim; ++i) EXPECT_EQ(c[i], 0.0);
  }
}

TEST(Trigger, FiresWhenTheGripperChangesByMoreThanDeltaG) {
  const TriggerConfig config;  // delta_g = 0.5
  EXPECT_FALSE(is_keyframe(0.0, 0.5, config.delta_g));
  EXPECT_TRUE(is_keyframe(0.0, 0.51, config.delta_g));
  EXPECT_TRUE(is_keyframe(1.0, 0.0, config.delta_g));
  EXPECT_EQ(keyframe_event(0.0, 1.0), GripperEvent::kClose);
  EXPECT_EQ(keyframe_event(1.0, 0.0), GripperEvent::kOpen);
}

TEST(Trigger, StartsOpenAndRemembersThePreviousCommand) {
  // Algorithm 2 initialises g_{t-1} = 0: a policy that starts closed triggers at t = 1.
  GripperTrigger trigger;
  const TriggerConfig config;
  const double g[] = {1.0, 1.0, 0.8, 0.2, 0.2, 0.9};
  const bool want[] = {true, false, false, true, false, true};
  for (int t = 0; t < 6; ++t) EXPECT_EQ(trigger.update(g[t], config), want[t]) << "t=" << t;
}

}  // namespace
}  // namespace fpc
