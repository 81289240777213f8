// The ablation baselines (latest, mean) and the peer ensembles (ACT, CogACT adaptive) that the
// dual-stream fusion is compared against, plus the factory for all methods.
#include <cmath>
#include <stdexcept>

#include "fusion/fuser.h"

namespace fpc {

namespace {
void require_predictions(std::span<const Action> predictions) {
  if (predictions.empty()) throw std::invalid_argument("fusion: no predictions for this step");
}

double dot7(const Action& a, const Action& b) {
  double s = 0;
  for (int i = 0; i < kActionDim; ++i) s += a.v[i] * b.v[i];
  return s;
}
}  // namespace

Action fuse_latest(std::span<const Action> predictions) {
  require_predictions(predictions);
  return predictions[0];
}

Action fuse_mean(std::span<const Action> predictions) {
  require_predictions(predictions);
  Action fused;
  for (const Action& a : predictions)
    for (int i = 0; i < kActionDim; ++i) fused.v[i] += a.v[i];
  for (int i = 0; i < kActionDim; ++i) fused.v[i] /= static_cast<double>(predictions.size());
  return fused;
}

// ACT (Zhao et al. 2023) temporal ensembling: w_i = exp(-k i) with i = 0 the OLDEST prediction,
// so with k > 0 older predictions weigh more; all 7 dimensions.
Action fuse_act(std::span<const Action> predictions, double k) {
  require_predictions(predictions);
  const std::size_t n = predictions.size();
  Action fused;
  double weight_sum = 0;
  for (std::size_t age = 0; age < n; ++age) {
    const double w = std::exp(-k * static_cast<double>(n - 1 - age));
    for (int i = 0; i < kActionDim; ++i) fused.v[i] += w * predictions[age].v[i];
    weight_sum += w;
  }
  for (int i = 0; i < kActionDim; ++i) fused.v[i] /= weight_sum;
  return fused;
}

// CogACT's adaptive ensemble: cosine similarity of the full 7-D action (gripper included) with
// the newest prediction, w = exp(alpha cos), normalised; all 7 dimensions.
Action fuse_adaptive(std::span<const Action> predictions, double alpha, double eps) {
  require_predictions(predictions);
  const Action& newest = predictions[0];
  const double newest_norm = std::sqrt(dot7(newest, newest));
  Action fused;
  double weight_sum = 0;
  for (const Action& a : predictions) {
    const double cos = dot7(a, newest) / (std::sqrt(dot7(a, a)) * newest_norm + eps);
    const double w = std::exp(alpha * cos);
    for (int i = 0; i < kActionDim; ++i) fused.v[i] += w * a.v[i];
    weight_sum += w;
  }
  for (int i = 0; i < kActionDim; ++i) fused.v[i] /= weight_sum;
  return fused;
}

namespace {
class DualStreamFuser final : public Fuser {
 public:
  DualStreamFuser(const FusionConfig& c, FusionMethod method, double lambda)
      : c_(c), method_(method), lambda_(lambda) {}
  Action fuse(std::span<const Action> p) const override {
    return fuse_dual_stream(p, c_.alpha, lambda_, c_.beta, c_.eps);
  }
  FusionMethod method() const override { return method_; }

 private:
  FusionConfig c_;
  FusionMethod method_;
  double lambda_;
};

class LatestFuser final : public Fuser {
 public:
  Action fuse(std::span<const Action> p) const override { return fuse_latest(p); }
  FusionMethod method() const override { return FusionMethod::kLatest; }
};

class MeanFuser final : public Fuser {
 public:
  Action fuse(std::span<const Action> p) const override { return fuse_mean(p); }
  FusionMethod method() const override { return FusionMethod::kMean; }
};

class ActFuser final : public Fuser {
 public:
  explicit ActFuser(double k) : k_(k) {}
  Action fuse(std::span<const Action> p) const override { return fuse_act(p, k_); }
  FusionMethod method() const override { return FusionMethod::kAct; }

 private:
  double k_;
};

class AdaptiveFuser final : public Fuser {
 public:
  AdaptiveFuser(double alpha, double eps) : alpha_(alpha), eps_(eps) {}
  Action fuse(std::span<const Action> p) const override { return fuse_adaptive(p, alpha_, eps_); }
  FusionMethod method() const override { return FusionMethod::kAdaptive; }

 private:
  double alpha_, eps_;
};
}  // namespace

std::unique_ptr<Fuser> make_fuser(const FusionConfig& config) {
  config.validate();
  switch (config.method) {
    case FusionMethod::kDualStream:
      return std::make_unique<DualStreamFuser>(config, FusionMethod::kDualStream, config.lambda);
    case FusionMethod::kNoDecay:
      return std::make_unique<DualStreamFuser>(config, FusionMethod::kNoDecay, 0.0);
    case FusionMethod::kLatest:
      return std::make_unique<LatestFuser>();
    case FusionMethod::kMean:
      return std::make_unique<MeanFuser>();
    case FusionMethod::kAct:
      return std::make_unique<ActFuser>(config.act_k);
    case FusionMethod::kAdaptive:
      return std::make_unique<AdaptiveFuser>(config.alpha, config.eps);
  }
  throw std::invalid_argument("fusion: unknown method");
}

}  // namespace fpc
