// Fusion methods against numbers worked out by hand from the paper's formulas (Sec. 3.3).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "fusion/fuser.h"
#include "fusion/fusion_stream.h"

namespace fpc {
namespace {

Action act(std::initializer_list<double> v) {
  Action a;
  int i = 0;
  for (double x : v) a[i++] = x;
  return a;
}

void expect_near(const Action& got, const Action& want, double tol = 1e-7) {
  for (int i = 0; i < kActionDim; ++i) EXPECT_NEAR(got[i], want[i], tol) << "dimension " << i;
}

double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

FusionConfig config_for(FusionMethod m) {
  FusionConfig c;
  c.method = m;
  return c;
}

const FusionMethod kAllMethods[] = {FusionMethod::kDualStream, FusionMethod::kLatest, FusionMethod::kMean,
                                    FusionMethod::kNoDecay,    FusionMethod::kAct,    FusionMethod::kAdaptive};

// Three predictions for step t, newest first:
//   p0 = [1,0,0,0,0,0] g0 = 1;  p1 = [1,1,0,0,0,0] g1 = 0;  p2 = [-1,0,0,0,0,0] g2 = 0.
// sim = 1, 1/sqrt(2), -1 (eps = 1e-7 shifts them by ~1e-7);
// s = sigmoid(0.1), sigmoid(0.0707107), sigmoid(-0.1) = 0.5249792, 0.5176702, 0.4750208;
// d = 1, exp(-0.01), exp(-0.02) = 1, 0.9900498, 0.9801987;
// s*d = 0.5249792, 0.5125216, 0.4656149, sum 1.5031157 -> w = 0.3492612, 0.3409719, 0.3097669;
// p_hat = [w0 + w1 - w2, w1, 0, 0, 0, 0] = [0.3804662, 0.3409719, 0...];
// g_hat = d0 / (1 + 0.9900498 + 0.9801987) = 0.3366722.
const std::vector<Action> kThree = {act({1, 0, 0, 0, 0, 0, 1}), act({1, 1, 0, 0, 0, 0, 0}),
                                    act({-1, 0, 0, 0, 0, 0, 0})};

TEST(DualStream, MatchesHandComputedWeights) {
  const Action fused = make_fuser(config_for(FusionMethod::kDualStream))->fuse(kThree);
  expect_near(fused, act({0.3804662, 0.3409719, 0, 0, 0, 0, 0.3366722}));
}

TEST(DualStream, BetaCancelsInTheNormalisation) {
  FusionConfig a = config_for(FusionMethod::kDualStream), b = a;
  a.beta = 0.0;
  b.beta = 0.9;
  expect_near(make_fuser(a)->fuse(kThree), make_fuser(b)->fuse(kThree), 1e-15);
}

TEST(DualStream, SingleClippedWeightsLieInTheSigmoidBand) {
  // With alpha = 0.1, s in (sigmoid(-0.1), sigmoid(0.1)) = (0.475, 0.525): the similarity barely matters.
  EXPECT_NEAR(sigmoid(0.1), 0.5249792, 1e-7);
  EXPECT_NEAR(sigmoid(-0.1), 0.4750208, 1e-7);
}

TEST(DualStream, NoDecayIsLambdaZero) {
  // lambda = 0: w = s / sum s = 0.5249792, 0.5176702, 0.4750208 over 1.5176702;
  // p_hat = [(0.5249792 + 0.5176702 - 0.4750208) / 1.5176702, 0.5176702 / 1.5176702] = [0.3740132, 0.3410954];
  // g_hat = 1/3.
  const Action fused = make_fuser(config_for(FusionMethod::kNoDecay))->fuse(kThree);
  expect_near(fused, act({0.3740132, 0.3410954, 0, 0, 0, 0, 1.0 / 3}));
  FusionConfig zero = config_for(FusionMethod::kDualStream);
  zero.lambda = 0;
  expect_near(make_fuser(zero)->fuse(kThree), fused, 1e-15);
}

TEST(DualStream, LargeAlphaFollowsTheSimilarPredictions) {
  // alpha = 50: s ~ 1, 1, 0 (sigmoid(-50) ~ 2e-22): the opposed prediction p2 drops out.
  FusionConfig c = config_for(FusionMethod::kDualStream);
  c.alpha = 50;
  const Action fused = make_fuser(c)->fuse(kThree);
  // w ~ [1, 0.9900498 * sigmoid(35.36)] normalised = [0.5025000, 0.4975000]
  EXPECT_NEAR(fused[0], 1.0, 1e-6);
  EXPECT_NEAR(fused[1], 0.9900498 / 1.9900498, 1e-6);
}

TEST(DualStream, ZeroNormPoseGivesNeutralSimilarity) {
  // The newest pose is zero: every sim = 0 / (0 + eps) = 0, s = 0.5 for all, so w = d / sum d.
  // p1 = [2,0,...], p2 = [0,4,...]: p_hat = [2 d1, 4 d2] / (1 + d1 + d2) = [0.6666444, 1.3200224];
  // g_hat = (d1 + d2) / (1 + d1 + d2) = 0.6633278.
  const std::vector<Action> preds = {act({0, 0, 0, 0, 0, 0, 0}), act({2, 0, 0, 0, 0, 0, 1}),
                                     act({0, 4, 0, 0, 0, 0, 1})};
  const Action fused = make_fuser(config_for(FusionMethod::kDualStream))->fuse(preds);
  const double D = 1 + 0.9900498337 + 0.9801986733;
  expect_near(fused, act({2 * 0.9900498337 / D, 4 * 0.9801986733 / D, 0, 0, 0, 0, (0.9900498337 + 0.9801986733) / D}));
  expect_near(fused, act({0.6666444, 1.3200224, 0, 0, 0, 0, 0.6633278}));
}

TEST(AllMethods, OnePredictionIsReturnedUnchanged) {
  const std::vector<Action> one = {act({0.1, -0.2, 0.3, 0.01, -0.02, 0.05, 1})};
  for (FusionMethod m : kAllMethods) {
    SCOPED_TRACE(std::string(to_string(m)));
    expect_near(make_fuser(config_for(m))->fuse(one), one[0], 1e-15);
  }
}

TEST(AllMethods, IdenticalPredictionsAreReturnedUnchanged) {
  const std::vector<Action> same(16, act({0.01, 0.02, -0.03, 0.001, 0.002, -0.05, 0.7}));
  for (FusionMethod m : kAllMethods) {
    SCOPED_TRACE(std::string(to_string(m)));
    expect_near(make_fuser(config_for(m))->fuse(same), same[0], 1e-14);
  }
}

TEST(Latest, IsTheNewestPrediction) {
  expect_near(make_fuser(config_for(FusionMethod::kLatest))->fuse(kThree), kThree[0], 0);
}

TEST(Mean, AveragesAllSevenDimensions) {
  expect_near(make_fuser(config_for(FusionMethod::kMean))->fuse(kThree), act({1.0 / 3, 1.0 / 3, 0, 0, 0, 0, 1.0 / 3}));
}

TEST(Act, OldestPredictionHasWeightOne) {
  // K = 3, k = 0.01, i = 0 the oldest (p2): weights p2: 1, p1: exp(-0.01), p0: exp(-0.02).
  // sum = 2.9702485; x = (0.9801987 + 0.9900498 - 1) / 2.9702485 = 0.3266557;
  // y = 0.9900498 / 2.9702485 = 0.3333222; g = 0.9801987 / 2.9702485 = 0.3300056.
  expect_near(make_fuser(config_for(FusionMethod::kAct))->fuse(kThree),
              act({0.3266557, 0.3333222, 0, 0, 0, 0, 0.3300056}));
}

TEST(Adaptive, CosineIncludesTheGripper) {
  // 7-D cosine against a0 = [1,0,0,0,0,0,1]: cos = 1, 1/2 (a1 = [1,1,0..,0]: 1 / (sqrt2 sqrt2)),
  // -1/sqrt2 (a2 = [-1,0,...,0]).
  // w = exp(0.1), exp(0.05), exp(-0.0707107) = 1.1051709, 1.0512711, 0.9317301, sum 3.0881721.
  // x = (1.1051709 + 1.0512711 - 0.9317301) / 3.0881721 = 0.3965809; y = 0.3404184; g = 0.3578720.
  expect_near(make_fuser(config_for(FusionMethod::kAdaptive))->fuse(kThree),
              act({0.3965809, 0.3404184, 0, 0, 0, 0, 0.3578720}));
}

TEST(FusionStream, EarlyStepsUseTheShorterHistory) {
  // N = H = 16, but at t = 1 only two predictions exist; the result equals fusing those two.
  FusionStream stream(config_for(FusionMethod::kDualStream), 16);
  std::vector<Action> c0(16, act({1, 0, 0, 0, 0, 0, 0})), c1(16, act({0, 1, 0, 0, 0, 0, 1}));
  expect_near(stream.step(c0), c0[0], 0);
  const Action fused = stream.step(c1);
  // t = 1: a^(0) = [0,1,..,1], a^(1) = [1,0,..,0]; sim = 1, 0; s = 0.5249792, 0.5; d = 1, 0.9900498.
  // w = 0.5249792 / (0.5249792 + 0.4950249) = 0.5146834; g = 1 / 1.9900498 = 0.5024999.
  expect_near(fused, act({0.4853166, 0.5146834, 0, 0, 0, 0, 0.5024999}));
  EXPECT_EQ(stream.history().available(), 2);
}

TEST(FusionStream, AgreementIsTheMeanSimilarityOfTheOlderPredictionsWithTheNewest) {
  // pose_agreement: the mean of Algorithm 1's sim_k over k >= 1 (eps = 1e-7 is negligible here).
  // {a0, a1, a2} = {[1,0..], [1,1,0..], [-1,0..]}: sim = 1/sqrt2, -1; mean = -0.1464466.
  const std::vector<Action> three = {act({1, 0, 0, 0, 0, 0, 1}), act({1, 1, 0, 0, 0, 0, 0}),
                                     act({-1, 0, 0, 0, 0, 0, 0})};
  EXPECT_NEAR(pose_agreement(three, 1e-7), -0.1464466, 1e-6);
  EXPECT_TRUE(std::isnan(pose_agreement(std::span<const Action>(three.data(), 1), 1e-7)));
  // A stream's agreement is that of the predictions it fused at its last step; it changes nothing.
  FusionStream stream(config_for(FusionMethod::kDualStream), 16);
  EXPECT_TRUE(std::isnan(stream.agreement())) << "before a step";
  std::vector<Action> c0(16, act({1, 0, 0, 0, 0, 0, 0})), c1(16, act({0, 1, 0, 0, 0, 0, 1}));
  stream.step(c0);
  EXPECT_TRUE(std::isnan(stream.agreement())) << "one prediction";
  const Action fused = stream.step(c1);
  EXPECT_NEAR(stream.agreement(), 0.0, 1e-12) << "orthogonal";
  expect_near(fused, act({0.4853166, 0.5146834, 0, 0, 0, 0, 0.5024999}));
  stream.reset();
  EXPECT_TRUE(std::isnan(stream.agreement()));
}

TEST(FusionStream, HistoryOneIsTheLatestPrediction) {
  FusionConfig c = config_for(FusionMethod::kDualStream);
  c.history = 1;
  FusionStream stream(c, 4);
  std::vector<Action> chunk(4);
  for (int t = 0; t < 5; ++t) {
    for (int k = 0; k < 4; ++k) chunk[k] = act({double(t), double(k), 0, 0, 0, 0, 0});
    expect_near(stream.step(chunk), chunk[0], 0);
  }
}

TEST(FusionConfig, RejectsOutOfRangeValues) {
  FusionConfig c;
  c.beta = 1.0;
  EXPECT_THROW(make_fuser(c), std::invalid_argument);
  c = {};
  c.alpha = 0;
  EXPECT_THROW(make_fuser(c), std::invalid_argument);
  c.method = FusionMethod::kAdaptive;  // CogACT's default: equal weights
  EXPECT_NO_THROW(make_fuser(c));
  c = {};
  c.lambda = -1;
  EXPECT_THROW(make_fuser(c), std::invalid_argument);
  c = {};
  c.history = -2;
  EXPECT_THROW(make_fuser(c), std::invalid_argument);
  EXPECT_THROW(parse_fusion_method("median"), std::invalid_argument);
  EXPECT_EQ(parse_fusion_method("no-decay"), FusionMethod::kNoDecay);
  EXPECT_THROW(make_fuser({})->fuse({}), std::invalid_argument);
}

TEST(FusionConfig, PaperDefaults) {
  const FusionConfig c;
  EXPECT_EQ(c.alpha, 0.1);
  EXPECT_EQ(c.lambda, 0.01);
  EXPECT_EQ(c.beta, 0.01);
  EXPECT_EQ(c.eps, 1e-7);
  EXPECT_EQ(c.history_for(16), 4);  // N: not in the paper, measured (docs/paper-notes.md)
  FusionConfig whole;
  whole.history = 0;
  EXPECT_EQ(whole.history_for(16), 16);
  EXPECT_EQ(c.method, FusionMethod::kDualStream);
}

}  // namespace
}  // namespace fpc
