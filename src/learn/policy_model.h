// The embedded VLA (paper Sec. 3.2, small): a CogACT-style policy.
//   vision:   two encoders over each camera image (a conv net and a ViT-style patch embedding),
//             their patch features concatenated and linearly projected to width d (paper Eq. 1),
//             plus a learned view embedding per camera
//   state:    optionally one proprioceptive token (end-effector x, y, z, yaw and the last gripper
//             command, standardised), beyond the paper
//   language: word embeddings; a pre-norm transformer over [BOS, vision tokens, state, language
//             tokens, COG] whose output at COG is the cognition token Z (paper Eq. 2)
//   shortcut: Z also receives, additively, the conv maps' spatial-softmax keypoints (where each
//             feature fires, Levine et al. 2016) and the state, beyond the paper: a from-scratch
//             transformer learns to attend to a few-pixel block slowly, and the DiT then sees
//             an almost constant Z (measured, docs/paper-notes.md)
//   FiLM:     optionally the instruction (learned queries attending over its positioned words, its
//             words position by position, or their mean)
//             scales and shifts the conv encoder's channels (Perez et al. 2018, as RT-1
//             does), beyond the paper: the keypoints then mark the blocks the instruction
//             names, not every block
//   action:   a DiT with AdaLN-Zero conditioning on the diffusion timestep and Z over an H x 7
//             chunk (DDPM, cosine schedule), sampled with DDIM (paper Eq. 3-4); it predicts the
//             clean chunk x0 as trained by default (--prediction sample), or the paper's noise
//             (epsilon; the default here only for configs older than the option)
//   target:   optionally (training only) a linear head on Z regresses where the named target is
//             grasped and placed, from the hand (the simulator's privileged task geometry), beyond
//             the paper: a dense signal that Z must locate the block the instruction names
// Only translation units that need libtorch include this header.
#pragma once

#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "learn/learn_api.h"

namespace fpc::learn {

inline constexpr int kStateDim = 5;     // x, y, z, yaw, last gripper command
inline constexpr int kFilmQueries = 2;  // film_input "attention": what to take, and where to put it
// The target head (target_weight > 0): the grasp and place positions [x, y, z] minus the
// hand's, in units of kTargetScale metres (10 cm).
inline constexpr int kTargetDim = 6;
inline constexpr double kTargetScale = 0.1;

struct PolicyConfig {
  int image_size = 96;  // the network's input (images are resized)
  int patch = 12;       // patch size: (96 / 12)^2 = 64 vision tokens
  int width = 128;      // d
  int heads = 4;
  int vlm_layers = 2;
  int dit_layers = 3;
  int max_words = 16;
  int vocab = 0;
  int horizon = 16;                                // H: current + 15 future actions
  std::vector<std::string> cameras = {"image_0"};  // RLDS camera keys, one token set each
  bool state = false;                              // a proprioceptive token
  bool keypoints = false;                          // the spatial-softmax / state shortcut into Z
  bool film = false;                               // the instruction modulates the conv encoder (FiLM)
  std::string film_input = "mean";                 // FiLM reads the mean word embedding, the "words" or
                                                   // "attention" (learned queries over the positioned words)
  int repeats = 1;                                 // diffusion samples per Z in the loss (CogACT)
  std::vector<double> state_mean, state_std;       // kStateDim each, when state
  int train_timesteps = 100;
  int sample_steps = 10;  // DDIM
  // Weight of an auxiliary regression of the whole chunk from Z (0: the paper's diffusion loss
  // alone). It gives the encoders a direct gradient, so Z carries the scene before the DiT has
  // learned to read it; inference still samples with DDIM.
  double aux_weight = 0.0;
  // Weight of the target head's regression from Z of the named target's grasp and place
  // positions relative to the hand (0: no head). The policy must then carry where the
  // instruction's block is in Z; inference does not use the head.
  double target_weight = 0.0;
  // What the DiT predicts: "epsilon" (the noise, paper Eq. 4) or "sample" (the clean chunk x0).
  std::string prediction = "epsilon";
  nlohmann::json to_json() const;
  static PolicyConfig from_json(const nlohmann::json& j);
};

// The network shape `fpc train policy` builds from its options (vocab and the state statistics
// come from the data; set by the caller). Throws std::invalid_argument on a patch that does not
// divide the image size.
PolicyConfig policy_config(const TrainPolicyOptions& options);

// The DDPM noise schedule (cosine, Nichol & Dhariwal 2021).
struct DiffusionSchedule {
  explicit DiffusionSchedule(int timesteps);
  torch::Tensor alpha_bar;  // [T], cumulative product of alphas
  int timesteps;
};

class PolicyNetImpl : public torch::nn::Module {
 public:
  explicit PolicyNetImpl(const PolicyConfig& config);
  // images [B, V, 3, S, S] float in [0, 1] (V cameras); words [B, max_words] int64; state
  // [B, kStateDim] standardised (ignored unless config.state) -> Z [B, d]
  torch::Tensor cognition(const torch::Tensor& images, const torch::Tensor& words, const torch::Tensor& state);
  // words [B, max_words] -> FiLM's per-channel gamma and beta for the conv encoder [B, 2 * (48 + 64)]
  // (a model with FiLM only).
  torch::Tensor film_modulation(const torch::Tensor& words);
  // noisy chunk [B, H, 7], timestep [B] int64, Z [B, d] -> the prediction [B, H, 7] (noise or x0)
  torch::Tensor denoise(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& z);
  // Diffusion training loss (MSE on the noise) for normalised chunks [B, H, 7], plus the target
  // head's MSE on `targets` [B, kTargetDim] (scaled offsets; needed when config.target_weight > 0).
  torch::Tensor loss(const torch::Tensor& images, const torch::Tensor& words, const torch::Tensor& state,
                     const torch::Tensor& chunks, torch::Generator& generator,
                     const torch::Tensor& targets = torch::Tensor());
  // The target head's prediction from Z [B, d] -> [B, kTargetDim] (a model with target_weight > 0).
  torch::Tensor target(const torch::Tensor& z);
  // DDIM sampling (eta = 0) from Gaussian noise drawn with `generator`: normalised chunks.
  torch::Tensor sample(const torch::Tensor& images, const torch::Tensor& words, const torch::Tensor& state,
                       torch::Generator& generator);
  // The same from a cognition token Z [B, d] already computed.
  torch::Tensor sample(const torch::Tensor& z, torch::Generator& generator);
  const PolicyConfig& config() const { return config_; }

 private:
  torch::Tensor film_modulation(const torch::Tensor& embedded, const torch::Tensor& words);
  PolicyConfig config_;
  DiffusionSchedule schedule_;
  torch::nn::Sequential conv_encoder_{nullptr};
  torch::nn::Linear film_{nullptr};
  torch::Tensor film_queries_, film_pos_;  // film_input "attention": [Q, d] queries, [1, W, d] positions
  torch::nn::Conv2d patch_encoder_{nullptr};
  torch::nn::Linear projector_{nullptr};
  torch::nn::Embedding word_embedding_{nullptr};
  torch::nn::Linear state_in_{nullptr}, keypoint_proj_{nullptr}, state_proj_{nullptr};
  torch::Tensor keypoint_temperature_;
  torch::Tensor bos_, cog_, vlm_pos_, view_embedding_;
  torch::nn::ModuleList vlm_{nullptr};
  torch::nn::LayerNorm vlm_norm_{nullptr};
  torch::nn::Linear action_in_{nullptr}, time_mlp1_{nullptr}, time_mlp2_{nullptr}, cond_proj_{nullptr};
  torch::Tensor action_pos_;
  torch::nn::ModuleList dit_blocks_{nullptr};
  torch::nn::LayerNorm final_norm_{nullptr};
  torch::nn::Linear final_mod_{nullptr}, action_out_{nullptr}, aux_head_{nullptr}, target_head_{nullptr};
};
TORCH_MODULE(PolicyNet);

// Timestep embedding: sinusoidal features [B, dim].
torch::Tensor timestep_embedding(const torch::Tensor& t, int dim);

}  // namespace fpc::learn
