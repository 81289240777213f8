#include "supervisor/correction.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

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

// One step as the controller shows it to a trigger: the gripper executed last, this step's
// proposal (its gripper binarised), the motion executed at the step before.
TriggerInput step_input(int t, double gripper, double proposed_g, double executed_dx, bool can_ask = true) {
  TriggerInput in;
  in.step = t;
  in.gripper = gripper;
  in.proposed.gripper() = proposed_g;
  in.proposal = true;
  in.can_ask = can_ask;
  in.executed[kDx] = executed_dx;
  in.executed.gripper() = gripper;
  return in;
}

TEST(Trigger, ThePapersTriggerInTheControllerComparesTheProposalWithTheExecutedGripper) {
  GripperTrigger trigger(0.5);
  EXPECT_EQ(trigger.name(), "gripper");
  EXPECT_EQ(trigger.update(step_input(0, 0.0, 1.0, 0)), GripperEvent::kClose);
  EXPECT_EQ(trigger.update(step_input(1, 0.0, 1.0, 0)), GripperEvent::kClose) << "a held change asks again";
  EXPECT_EQ(trigger.update(step_input(2, 1.0, 0.0, 0)), GripperEvent::kOpen);
  EXPECT_FALSE(trigger.update(step_input(3, 1.0, 1.0, 0)));
  EXPECT_TRUE(trigger.update(step_input(4, 0.0, 1.0, 0, /*can_ask=*/false))) << "a keyframe with nobody to ask";
  TriggerInput none = step_input(5, 0.0, 1.0, 0);
  none.proposal = false;
  EXPECT_FALSE(trigger.update(none)) << "no proposal (the policy failed)";
  none.proposal = true;
  none.proposed.gripper() = std::nan("");
  EXPECT_FALSE(trigger.update(none));
}

TEST(Trigger, HesitationAsksWhenTheHandStallsWithTheGripperUnchangedAtMostOncePerCooldown) {
  // N = 3, motion 0.005 m, W = 4. The hand moves 1 cm a step at steps 0-2, then stops: the window
  // (the three executed steps before t) is first still at t = 6; then every 4 steps.
  HesitationConfig c;
  c.steps = 3;
  c.motion = 0.005;
  c.cooldown = 4;
  HesitationTrigger trigger(c);
  EXPECT_EQ(trigger.name(), "hesitation");
  std::vector<int> asked;
  for (int t = 0; t < 16; ++t) {
    const double dx = t >= 1 && t <= 3 ? 0.01 : 0.0;  // executed at t - 1
    if (const auto e = trigger.update(step_input(t, 0.0, 0.0, dx))) {
      EXPECT_EQ(*e, GripperEvent::kClose) << "open: asks whether to close";
      asked.push_back(t);
    }
  }
  EXPECT_EQ(asked, (std::vector<int>{6, 10, 14}));

  // A step where nobody can be asked does not start the cooldown; a proposed gripper change is
  // the paper's trigger's; closed, it asks whether to open.
  trigger.reset();
  for (int t = 0; t < 3; ++t) EXPECT_FALSE(trigger.update(step_input(t, 1.0, 1.0, 0)));
  EXPECT_FALSE(trigger.update(step_input(3, 1.0, 1.0, 0, /*can_ask=*/false)));
  EXPECT_FALSE(trigger.update(step_input(4, 1.0, 0.0, 0))) << "a gripper change proposed";
  EXPECT_EQ(trigger.update(step_input(5, 1.0, 1.0, 0)), GripperEvent::kOpen);

  // Back and forth is no motion (net); a gripper change inside the window is no hesitation.
  HesitationConfig four = c;
  four.steps = 4;
  HesitationTrigger dithering(four);
  std::vector<int> back_and_forth;
  for (int t = 0; t < 7; ++t)
    if (dithering.update(step_input(t, 0.0, 0.0, t % 2 ? 0.01 : -0.01))) back_and_forth.push_back(t);
  EXPECT_EQ(back_and_forth, (std::vector<int>{4})) << "+1, -1, +1, -1 cm: no net motion";
  trigger.reset();
  const double g[] = {0, 0, 1, 1, 1, 1};
  std::vector<int> after_change;
  for (int t = 1; t < 6; ++t)
    if (trigger.update(step_input(t, g[t - 1], g[t - 1], 0))) after_change.push_back(t);
  EXPECT_EQ(after_change, (std::vector<int>{5})) << "three steps closed before asking";
}

TEST(Trigger, HesitationsOtherRuleAsksWhenTheChunksStopAgreeing) {
  HesitationConfig c;
  c.steps = 2;
  c.cooldown = 10;
  c.rule = HesitationRule::kDisagree;
  c.agreement = 0.0;
  HesitationTrigger trigger(c);
  const double agreement[] = {NAN, 0.9, 0.8, 0.5, -0.4, -0.6, -0.9};
  std::vector<int> asked;
  for (int t = 0; t < 7; ++t) {
    TriggerInput in = step_input(t, 0.0, 0.0, 0.02);  // the hand moves: the still rule would not ask
    in.agreement = agreement[t];
    if (trigger.update(in)) asked.push_back(t);
  }
  EXPECT_EQ(asked, (std::vector<int>{5})) << "the mean of the last two agreements below 0 first at t = 5";
  EXPECT_EQ(parse_hesitation_rule("either"), HesitationRule::kEither);
  EXPECT_EQ(to_string(HesitationRule::kDisagree), "disagree");
  EXPECT_THROW(parse_hesitation_rule("calm"), std::invalid_argument);
}

TEST(Trigger, AfterGraspAsksTheCloseQuestionKStepsAfterAnExecutedClose) {
  AfterGraspConfig c;
  c.steps = 3;
  AfterGraspTrigger trigger(c);
  EXPECT_EQ(trigger.name(), "after-grasp");
  // Closed at step 2 (executed 1 from the input of step 3): asks at step 5, once.
  std::vector<int> asked;
  for (int t = 0; t < 12; ++t) {
    const double g = t >= 3 ? 1.0 : 0.0;
    if (const auto e = trigger.update(step_input(t, g, g, 0))) {
      EXPECT_EQ(*e, GripperEvent::kClose);
      asked.push_back(t);
    }
  }
  EXPECT_EQ(asked, (std::vector<int>{5}));
  // Nobody to ask at step 5: the first step after that can; reopened before: nothing.
  trigger.reset();
  asked.clear();
  for (int t = 0; t < 12; ++t) {
    const double g = t >= 3 ? 1.0 : 0.0;
    if (trigger.update(step_input(t, g, g, 0, /*can_ask=*/t != 5 && t != 6))) asked.push_back(t);
  }
  EXPECT_EQ(asked, (std::vector<int>{7}));
  trigger.reset();
  for (int t = 0; t < 12; ++t) {
    const double g = t >= 3 && t < 5 ? 1.0 : 0.0;
    EXPECT_FALSE(trigger.update(step_input(t, g, g, 0))) << t;
  }
}

TEST(Trigger, AfterGraspsClosureGateAsksOnlyWhenTheFingersShut) {
  AfterGraspConfig c;
  c.steps = 3;
  c.min_closure = 0.9;
  AfterGraspTrigger trigger(c);
  // Closed at step 2; at step 5 the fingers stopped at 0.6 (something between them): not asked.
  auto asked_at = [&](double closure) {
    trigger.reset();
    std::vector<int> asked;
    for (int t = 0; t < 12; ++t) {
      const double g = t >= 3 ? 1.0 : 0.0;
      TriggerInput in = step_input(t, g, g, 0);
      in.closure = closure;
      if (trigger.update(in)) asked.push_back(t);
    }
    return asked;
  };
  EXPECT_EQ(asked_at(0.6), (std::vector<int>{})) << "a grasp that holds something is not asked about";
  EXPECT_EQ(asked_at(1.0), (std::vector<int>{5})) << "fingers shut on nothing: asked";
  EXPECT_EQ(asked_at(0.9), (std::vector<int>{5})) << "at the gate: asked";
  EXPECT_EQ(asked_at(std::numeric_limits<double>::quiet_NaN()), (std::vector<int>{5})) << "unknown: asked";
  c.min_closure = 0;  // the default: always asked
  AfterGraspTrigger ungated(c);
  int n = 0;
  for (int t = 0; t < 12; ++t) {
    const double g = t >= 3 ? 1.0 : 0.0;
    TriggerInput in = step_input(t, g, g, 0);
    in.closure = 0.6;
    n += ungated.update(in).has_value();
  }
  EXPECT_EQ(n, 1);
}

TEST(Trigger, TheConfigurationIsCheckedWithTheOptionsName) {
  auto message = [](const TriggerConfig& c) {
    try {
      c.validate();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  TriggerConfig c;
  EXPECT_EQ(message(c), "") << "the paper's trigger alone, the default";
  EXPECT_EQ(make_triggers(c).size(), 1u);
  c.names = parse_trigger_names("gripper,after-grasp,hesitation");
  EXPECT_EQ(message(c), "");
  const auto triggers = make_triggers(c);
  ASSERT_EQ(triggers.size(), 3u);
  EXPECT_EQ(triggers[0]->name(), "gripper");
  EXPECT_EQ(triggers[1]->name(), "hesitation");
  EXPECT_EQ(triggers[2]->name(), "after-grasp");
  for (const auto& [list, why] : std::vector<std::pair<std::string, std::string>>{
           {"gripper,bogus", "--triggers 'gripper,bogus' (triggers=): unknown trigger 'bogus'"},
           {"gripper,", "unknown trigger ''"},
           {"gripper,hesitation,hesitation", "'hesitation' named twice"},
           {"hesitation", "must name gripper"}}) {
    c.names = parse_trigger_names(list);
    EXPECT_NE(message(c).find(why), std::string::npos) << list << ": " << message(c);
  }
  c.names = {"gripper"};
  auto bad = [&](auto edit, const std::string& option) {
    TriggerConfig b;
    edit(b);
    EXPECT_NE(message(b).find(option), std::string::npos) << message(b);
  };
  bad([](TriggerConfig& b) { b.hesitation.steps = 0; }, "--hesitation-steps (hesitation_steps=) must be >= 1");
  bad([](TriggerConfig& b) { b.hesitation.motion = -1; }, "--hesitation-motion");
  bad([](TriggerConfig& b) { b.hesitation.motion = NAN; }, "--hesitation-motion");
  bad([](TriggerConfig& b) { b.hesitation.cooldown = 0; }, "--hesitation-cooldown");
  bad([](TriggerConfig& b) { b.hesitation.agreement = 1.5; }, "--hesitation-agreement");
  bad([](TriggerConfig& b) { b.after_grasp.steps = 0; }, "--after-grasp-steps (after_grasp_steps=)");
  bad([](TriggerConfig& b) { b.after_grasp.min_closure = 1.5; }, "--after-grasp-closure (after_grasp_closure=)");
}

}  // namespace
}  // namespace fpc
