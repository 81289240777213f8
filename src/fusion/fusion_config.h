// Configuration of action fusion (paper Sec. 3.3), with the paper's defaults (Sec. 4.1).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace fpc {

enum class FusionMethod {
  kDualStream,  // Algorithm 1: cosine-sigmoid similarity x time decay on the pose, decay on the gripper
  kLatest,      // ablation "use latest prediction": a_t^(0)
  kMean,        // ablation "directly average": mean of all 7 dimensions
  kNoDecay,     // ablation "w/o time decay": dual-stream with lambda = 0
  kAct,         // peer: ACT temporal ensembling, weights exp(-act_k * i), i = 0 the oldest
  kAdaptive,    // peer: CogACT adaptive ensemble, weights exp(alpha * cos) over all 7 dimensions
};

struct FusionConfig {
  FusionMethod method = FusionMethod::kDualStream;
  double alpha = 0.1;    // sigmoid scale (dual-stream) / exponent scale (adaptive)
  double lambda = 0.01;  // time-decay coefficient
  double beta = 0.01;    // regularisation factor in [0, 1); it cancels in the normalisation
  double eps = 1e-7;     // cosine-similarity stabiliser
  // N, chunks fused per step (0 = the chunk length H). The paper gives no N; CogACT, whose
  // ensembler FPC-VLA extends, uses 7 (WidowX) and 2 (Google Robot). Measured in closed loop
  // on three policies, N = 4 beat N = H = 16 by 6 to 14 points: with a long, nearly flat history
  // the old chunks' planned gripper change fires before the hand gets there (docs/paper-notes.md).
  int history = 4;
  double act_k = 0.01;  // ACT's temporal-ensembling coefficient

  // Throws std::invalid_argument naming the field when a value is out of its range.
  void validate() const;
  // N for chunks of `horizon` rows.
  int history_for(int horizon) const { return history > 0 ? history : horizon; }
};

std::string_view to_string(FusionMethod method);
// Accepts the CLI spellings: dual-stream, latest, mean, no-decay, act, adaptive.
FusionMethod parse_fusion_method(std::string_view name);
const std::vector<std::string>& fusion_method_names();

}  // namespace fpc
