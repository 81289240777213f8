#include "learn/policy_model.h"

#include <cmath>
#include <stdexcept>

namespace fpc::learn {

nlohmann::json PolicyConfig::to_json() const {
  return {{"image_size", image_size},
          {"patch", patch},
          {"width", width},
          {"heads", heads},
          {"vlm_layers", vlm_layers},
          {"dit_layers", dit_layers},
          {"max_words", max_words},
          {"vocab", vocab},
          {"horizon", horizon},
          {"train_timesteps", train_timesteps},
          {"sample_steps", sample_steps},
          {"aux_weight", aux_weight},
          {"target_weight", target_weight},
          {"prediction", prediction},
          {"cameras", cameras},
          {"state", state},
          {"keypoints", keypoints},
          {"film", film},
          {"film_input", film_input},
          {"repeats", repeats},
          {"state_mean", state_mean},
          {"state_std", state_std}};
}

namespace {
void check_film_input(const std::string& v, const std::string& who) {
  if (v != "mean" && v != "words" && v != "attention")
    throw std::invalid_argument(who + " must be mean, words or attention");
}
}  // namespace

PolicyConfig PolicyConfig::from_json(const nlohmann::json& j) {
  PolicyConfig c;
  c.image_size = j.at("image_size");
  c.patch = j.at("patch");
  c.width = j.at("width");
  c.heads = j.at("heads");
  c.vlm_layers = j.at("vlm_layers");
  c.dit_layers = j.at("dit_layers");
  c.max_words = j.at("max_words");
  c.vocab = j.at("vocab");
  c.horizon = j.at("horizon");
  c.train_timesteps = j.at("train_timesteps");
  c.sample_steps = j.at("sample_steps");
  c.aux_weight = j.value("aux_weight", 0.0);
  c.target_weight = j.value("target_weight", 0.0);
  c.prediction = j.value("prediction", "epsilon");
  c.cameras = j.value("cameras", std::vector<std::string>{"image_0"});
  c.state = j.value("state", false);
  c.keypoints = j.value("keypoints", false);
  c.film = j.value("film", false);
  c.film_input = j.value("film_input", "mean");
  check_film_input(c.film_input, "policy config: film_input");
  c.repeats = j.value("repeats", 1);
  if (c.repeats < 1) throw std::invalid_argument("policy config: repeats must be >= 1");
  if (c.patch < 1 || c.image_size % c.patch != 0)
    throw std::invalid_argument("policy config: patch " + std::to_string(c.patch) + " does not divide image_size " +
                                std::to_string(c.image_size));
  c.state_mean = j.value("state_mean", std::vector<double>{});
  c.state_std = j.value("state_std", std::vector<double>{});
  if (c.cameras.empty()) throw std::invalid_argument("policy config: no cameras");
  if (c.state && (c.state_mean.size() != kStateDim || c.state_std.size() != kStateDim))
    throw std::invalid_argument("policy config: state_mean / state_std must have 5 values");
  if (c.prediction != "epsilon" && c.prediction != "sample")
    throw std::invalid_argument("policy config: prediction must be epsilon or sample");
  return c;
}

PolicyConfig policy_config(const TrainPolicyOptions& o) {
  PolicyConfig config;
  config.aux_weight = o.aux_weight;
  if (o.target_weight < 0) throw std::invalid_argument("train policy: --target-weight must be >= 0");
  config.target_weight = o.target_weight;
  config.prediction = o.prediction;
  config.cameras = o.cameras;
  config.state = o.state;
  config.keypoints = o.keypoints;
  config.film = o.film;
  config.film_input = o.film_input;
  check_film_input(config.film_input, "train policy: --film-input");
  config.patch = o.patch;
  config.image_size = o.image_size;
  if (config.image_size < 16 || config.image_size > 512)
    throw std::invalid_argument("train policy: --image-size must be in 16..512");
  config.repeats = o.repeats;
  if (config.image_size % config.patch != 0)
    throw std::invalid_argument("train policy: --patch " + std::to_string(o.patch) + " does not divide " +
                                std::to_string(config.image_size));
  return config;
}

DiffusionSchedule::DiffusionSchedule(int T) : timesteps(T) {
  // alpha_bar(t) = f(t) / f(0), f(t) = cos^2(((t / T) + s) / (1 + s) * pi / 2), s = 0.008, with
  // betas clipped at 0.999 as in the improved-DDPM paper.
  std::vector<double> ab(T);
  const double s = 0.008;
  auto f = [&](double t) { return std::pow(std::cos((t / T + s) / (1 + s) * M_PI / 2), 2); };
  double prod = 1.0;
  for (int t = 0; t < T; ++t) {
    const double beta = std::min(1.0 - f(t + 1) / f(t), 0.999);
    prod *= 1.0 - beta;
    ab[t] = prod;
  }
  alpha_bar = torch::tensor(std::vector<float>(ab.begin(), ab.end()));
}

torch::Tensor timestep_embedding(const torch::Tensor& t, int dim) {
  const int half = dim / 2;
  auto freqs = torch::exp(-std::log(10000.0) * torch::arange(half, torch::kFloat32) / half);
  auto args = t.to(torch::kFloat32).unsqueeze(1) * freqs.unsqueeze(0);
  return torch::cat({torch::cos(args), torch::sin(args)}, 1);
}

namespace {

// A DiT block with AdaLN-Zero: the conditioning vector gives shift, scale and gate for the
// attention and the MLP sub-blocks; gates start at zero so each block starts as the identity.
class DitBlockImpl : public torch::nn::Module {
 public:
  DitBlockImpl(int width, int heads)
      : norm1_(register_module("norm1",
                               torch::nn::LayerNorm(torch::nn::LayerNormOptions({width}).elementwise_affine(false)))),
        attention_(register_module("attention",
                                   torch::nn::MultiheadAttention(torch::nn::MultiheadAttentionOptions(width, heads)))),
        norm2_(register_module("norm2",
                               torch::nn::LayerNorm(torch::nn::LayerNormOptions({width}).elementwise_affine(false)))),
        mlp1_(register_module("mlp1", torch::nn::Linear(width, 4 * width))),
        mlp2_(register_module("mlp2", torch::nn::Linear(4 * width, width))),
        modulation_(register_module("modulation", torch::nn::Linear(width, 6 * width))) {
    torch::nn::init::zeros_(modulation_->weight);
    torch::nn::init::zeros_(modulation_->bias);
  }
  // x [B, H, d], c [B, d]
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& c) {
    auto m = modulation_->forward(torch::silu(c)).unsqueeze(1).chunk(6, 2);
    auto h = norm1_->forward(x) * (1 + m[1]) + m[0];
    auto hs = h.transpose(0, 1);  // [H, B, d] for MultiheadAttention
    auto attended = std::get<0>(attention_->forward(hs, hs, hs)).transpose(0, 1);
    x = x + m[2] * attended;
    h = norm2_->forward(x) * (1 + m[4]) + m[3];
    x = x + m[5] * mlp2_->forward(torch::gelu(mlp1_->forward(h)));
    return x;
  }

 private:
  torch::nn::LayerNorm norm1_;
  torch::nn::MultiheadAttention attention_;
  torch::nn::LayerNorm norm2_;
  torch::nn::Linear mlp1_, mlp2_, modulation_;
};
TORCH_MODULE(DitBlock);

// A pre-norm transformer block (libtorch 1.13's TransformerEncoderLayer is post-norm only): the
// residual stream stays unnormalised, so the COG token's output keeps what the vision tokens add.
class VlmBlockImpl : public torch::nn::Module {
 public:
  VlmBlockImpl(int width, int heads)
      : norm1_(register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})))),
        attention_(register_module("attention",
                                   torch::nn::MultiheadAttention(torch::nn::MultiheadAttentionOptions(width, heads)))),
        norm2_(register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})))),
        mlp1_(register_module("mlp1", torch::nn::Linear(width, 4 * width))),
        mlp2_(register_module("mlp2", torch::nn::Linear(4 * width, width))) {}
  // x [S, B, d]; pad [B, S] (true: ignored)
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& pad) {
    auto h = norm1_->forward(x);
    x = x + std::get<0>(attention_->forward(h, h, h, pad));
    return x + mlp2_->forward(torch::gelu(mlp1_->forward(norm2_->forward(x))));
  }

 private:
  torch::nn::LayerNorm norm1_;
  torch::nn::MultiheadAttention attention_;
  torch::nn::LayerNorm norm2_;
  torch::nn::Linear mlp1_, mlp2_;
};
TORCH_MODULE(VlmBlock);

// Channels of the conv encoder's layers that FiLM modulates (the outputs of its 2nd and 3rd convs).
constexpr int kFilmChannels[2] = {48, 64};

// 96 -> 48 -> 24 -> 12 -> 12 (then adaptive pooling to the patch grid). cognition() runs the
// convs (indices 0, 2, 4, 6) itself to put FiLM between them; the GELUs are torch::gelu there.
torch::nn::Sequential conv_encoder(int out_channels) {
  return torch::nn::Sequential(
      torch::nn::Conv2d(torch::nn::Conv2dOptions(3, 32, 3).stride(2).padding(1)), torch::nn::GELU(),
      torch::nn::Conv2d(torch::nn::Conv2dOptions(32, 48, 3).stride(2).padding(1)), torch::nn::GELU(),
      torch::nn::Conv2d(torch::nn::Conv2dOptions(48, out_channels, 3).stride(2).padding(1)), torch::nn::GELU(),
      torch::nn::Conv2d(torch::nn::Conv2dOptions(out_channels, out_channels, 3).padding(1)));
}

}  // namespace

PolicyNetImpl::PolicyNetImpl(const PolicyConfig& c) : config_(c), schedule_(c.train_timesteps) {
  const int d = c.width, grid = c.image_size / c.patch, views = static_cast<int>(c.cameras.size());
  const int tokens = views * grid * grid + (c.state ? 1 : 0);
  conv_encoder_ = register_module("conv_encoder", conv_encoder(64));
  if (c.film) {  // zero-initialised: the encoder starts unmodulated
    const int in = c.film_input == "words" ? c.max_words * d : c.film_input == "attention" ? kFilmQueries * d : d;
    film_ = register_module("film", torch::nn::Linear(in, 2 * (kFilmChannels[0] + kFilmChannels[1])));
    torch::nn::init::zeros_(film_->weight);
    torch::nn::init::zeros_(film_->bias);
    if (c.film_input == "attention") {
      film_queries_ = register_parameter("film_queries", torch::randn({kFilmQueries, d}) * 0.02);
      film_pos_ = register_parameter("film_pos", torch::randn({1, c.max_words, d}) * 0.02);
    }
  }
  patch_encoder_ =
      register_module("patch_encoder", torch::nn::Conv2d(torch::nn::Conv2dOptions(3, 64, c.patch).stride(c.patch)));
  projector_ = register_module("projector", torch::nn::Linear(128, d));
  word_embedding_ = register_module("word_embedding", torch::nn::Embedding(std::max(c.vocab, 3), d));
  bos_ = register_parameter("bos", torch::randn({1, 1, d}) * 0.02);
  cog_ = register_parameter("cog", torch::randn({1, 1, d}) * 0.02);
  vlm_pos_ = register_parameter("vlm_pos", torch::randn({1, 1 + tokens + c.max_words + 1, d}) * 0.02);
  view_embedding_ = register_parameter("view_embedding", torch::randn({views, 1, d}) * 0.02);
  if (c.state) state_in_ = register_module("state_in", torch::nn::Linear(kStateDim, d));
  vlm_ = register_module("vlm", torch::nn::ModuleList());
  for (int i = 0; i < c.vlm_layers; ++i) vlm_->push_back(VlmBlock(d, c.heads));
  vlm_norm_ = register_module("vlm_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d})));
  if (c.keypoints) {
    keypoint_proj_ = register_module("keypoint_proj", torch::nn::Linear(views * 64 * 2, d));
    keypoint_temperature_ = register_parameter("keypoint_temperature", torch::ones({1}));
    if (c.state) state_proj_ = register_module("state_proj", torch::nn::Linear(kStateDim, d));
  }
  action_in_ = register_module("action_in", torch::nn::Linear(7, d));
  action_pos_ = register_parameter("action_pos", torch::randn({1, c.horizon, d}) * 0.02);
  time_mlp1_ = register_module("time_mlp1", torch::nn::Linear(d, d));
  time_mlp2_ = register_module("time_mlp2", torch::nn::Linear(d, d));
  cond_proj_ = register_module("cond_proj", torch::nn::Linear(d, d));
  dit_blocks_ = register_module("dit_blocks", torch::nn::ModuleList());
  for (int i = 0; i < c.dit_layers; ++i) dit_blocks_->push_back(DitBlock(d, c.heads));
  final_norm_ =
      register_module("final_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).elementwise_affine(false)));
  final_mod_ = register_module("final_mod", torch::nn::Linear(d, 2 * d));
  action_out_ = register_module("action_out", torch::nn::Linear(d, 7));
  torch::nn::init::zeros_(final_mod_->weight);
  torch::nn::init::zeros_(final_mod_->bias);
  if (c.aux_weight > 0) aux_head_ = register_module("aux_head", torch::nn::Linear(d, c.horizon * 7));
  if (c.target_weight > 0) target_head_ = register_module("target_head", torch::nn::Linear(d, kTargetDim));
}

torch::Tensor PolicyNetImpl::film_modulation(const torch::Tensor& words) {
  return film_modulation(word_embedding_->forward(words), words);
}

torch::Tensor PolicyNetImpl::film_modulation(const torch::Tensor& embedded, const torch::Tensor& words) {
  if (!config_.film) throw std::logic_error("policy: film_modulation of a model without FiLM");
  auto keep = words.ne(0).unsqueeze(2).to(torch::kFloat32);
  torch::Tensor sentence;
  if (config_.film_input == "words") {
    sentence = (embedded * keep).flatten(1);  // [B, W*d]
  } else if (config_.film_input == "attention") {
    // Each learned query reads the words with their positions: [B, W, d] keys -> [B, Q, d]. The
    // queries start near zero, so each starts as the mean; with the positions one can learn to
    // read the block to take and another the place ("red on green" vs "green on red").
    auto keys = embedded + film_pos_;
    auto scores = torch::matmul(film_queries_.unsqueeze(0), keys.transpose(1, 2)) / std::sqrt(double(config_.width));
    scores = scores.masked_fill(words.eq(0).unsqueeze(1), -1e9);  // [B, Q, W]; no word at all: uniform
    sentence = torch::matmul(torch::softmax(scores, 2), embedded * keep).flatten(1);  // [B, Q*d]
  } else {
    sentence = (embedded * keep).sum(1) / keep.sum(1).clamp_min(1);  // [B, d]
  }
  return film_->forward(sentence);
}

torch::Tensor PolicyNetImpl::cognition(const torch::Tensor& images, const torch::Tensor& words,
                                       const torch::Tensor& state) {
  const int grid = config_.image_size / config_.patch;
  const auto B = images.size(0), V = images.size(1);
  if (V != static_cast<int64_t>(config_.cameras.size()))
    throw std::invalid_argument("policy: " + std::to_string(V) + " camera images for a model of " +
                                std::to_string(config_.cameras.size()));
  auto flat = images.flatten(0, 1);                 // [B*V, 3, S, S]
  auto embedded = word_embedding_->forward(words);  // [B, W, d]
  // FiLM: the instruction gives per channel (1 + gamma) and beta after the 2nd and 3rd convs;
  // without it those points pass through unchanged.
  std::vector<torch::Tensor> film_parts;
  if (config_.film) {
    auto mod = film_modulation(embedded, words).repeat_interleave(V, 0);  // [B*V, 2 * (48 + 64)]
    film_parts = mod.split({kFilmChannels[0], kFilmChannels[0], kFilmChannels[1], kFilmChannels[1]}, 1);
  }
  auto film = [&](const torch::Tensor& x, int k) {
    if (film_parts.empty()) return x;
    const auto& gamma = film_parts[2 * k];
    const auto& beta = film_parts[2 * k + 1];
    return x * (1 + gamma.view({-1, x.size(1), 1, 1})) + beta.view({-1, x.size(1), 1, 1});
  };
  auto conv = [&](int i, const torch::Tensor& x) { return conv_encoder_->at<torch::nn::Conv2dImpl>(i).forward(x); };
  auto h1 = torch::gelu(conv(0, flat));
  auto h2 = torch::gelu(film(conv(2, h1), 0));
  auto h3 = torch::gelu(film(conv(4, h2), 1));
  auto maps = conv(6, h3);                                                      // [B*V, 64, h, w]
  auto pooled = torch::adaptive_avg_pool2d(maps, {grid, grid});                 // [B*V, 64, g, g]
  auto patches = patch_encoder_->forward(flat);                                 // [B*V, 64, g, g]
  auto features = torch::cat({pooled, patches}, 1).flatten(2).transpose(1, 2);  // [B*V, g*g, 128]
  auto vision = (projector_->forward(features).view({B, V, grid * grid, -1}) + view_embedding_.unsqueeze(0))
                    .flatten(1, 2);  // [B, V*g*g, d]
  std::vector<torch::Tensor> parts = {bos_.expand({B, 1, -1}), vision};
  if (config_.state) parts.push_back(state_in_->forward(state).unsqueeze(1));
  const int64_t prefix = 1 + vision.size(1) + (config_.state ? 1 : 0);
  // Only the words up to the batch's longest instruction enter the sequence: the padding after
  // them is masked out of attention, so dropping it changes nothing at COG (and, at 16 word
  // slots for instructions of 4-8 words, saves a fifth of the VLM). COG keeps its position.
  const auto used = words.ne(0).any(0).nonzero();
  const int64_t length = used.numel() ? used.max().item<int64_t>() + 1 : 0;
  const auto sentence_words = words.narrow(1, 0, length);
  parts.push_back(embedded.narrow(1, 0, length));
  parts.push_back(cog_.expand({B, 1, -1}));
  const auto positions = torch::cat({vlm_pos_.narrow(1, 0, prefix + length), vlm_pos_.narrow(1, -1, 1)}, 1);
  auto sequence = torch::cat(parts, 1) + positions;
  // Padding words are masked out of attention.
  auto pad = torch::cat(
      {torch::zeros({B, prefix}, torch::kBool), sentence_words.eq(0), torch::zeros({B, 1}, torch::kBool)}, 1);
  auto x = sequence.transpose(0, 1);  // [S, B, d]
  for (const auto& block : *vlm_) x = block->as<VlmBlock>()->forward(x, pad);
  auto z = vlm_norm_->forward(x[-1]);  // the COG token: Z [B, d]
  if (!config_.keypoints) return z;
  // Spatial softmax: per channel, the expected (x, y) of its activation over the map, in [-1, 1].
  const auto h = maps.size(2), w = maps.size(3);
  auto attention = torch::softmax(maps.flatten(2) / keypoint_temperature_, 2);  // [B*V, 64, h*w]
  auto ys = torch::linspace(-1, 1, h).view({h, 1}).expand({h, w}).reshape({1, 1, h * w});
  auto xs = torch::linspace(-1, 1, w).view({1, w}).expand({h, w}).reshape({1, 1, h * w});
  auto keypoints = torch::cat({(attention * xs).sum(2), (attention * ys).sum(2)}, 1).view({B, -1});  // [B, V*128]
  z = z + keypoint_proj_->forward(keypoints);
  if (config_.state) z = z + state_proj_->forward(state);
  return z;
}

torch::Tensor PolicyNetImpl::denoise(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& z) {
  auto temb = time_mlp2_->forward(torch::silu(time_mlp1_->forward(timestep_embedding(t, config_.width))));
  auto c = temb + cond_proj_->forward(z);
  auto h = action_in_->forward(x) + action_pos_;
  for (const auto& block : *dit_blocks_) h = block->as<DitBlock>()->forward(h, c);
  auto m = final_mod_->forward(torch::silu(c)).unsqueeze(1).chunk(2, 2);
  h = final_norm_->forward(h) * (1 + m[1]) + m[0];
  return action_out_->forward(h);
}

torch::Tensor PolicyNetImpl::loss(const torch::Tensor& images, const torch::Tensor& words, const torch::Tensor& state,
                                  const torch::Tensor& clean_chunks, torch::Generator& gen,
                                  const torch::Tensor& targets) {
  auto z = cognition(images, words, state);
  torch::Tensor target_loss;
  if (config_.target_weight > 0) {
    if (!targets.defined() || targets.dim() != 2 || targets.size(0) != z.size(0) || targets.size(1) != kTargetDim)
      throw std::invalid_argument("policy: the target head needs targets [B, " + std::to_string(kTargetDim) + "]");
    target_loss = torch::mse_loss(target_head_->forward(z), targets);
  }
  // CogACT's repeated diffusion: several noise draws per cognition token, cheap next to the VLM.
  torch::Tensor chunks = clean_chunks;
  if (config_.repeats > 1) {
    z = z.repeat_interleave(config_.repeats, 0);
    chunks = clean_chunks.repeat_interleave(config_.repeats, 0);
  }
  const auto B = chunks.size(0);
  auto t = torch::randint(0, schedule_.timesteps, {B}, gen, torch::kInt64);
  auto noise = torch::randn(chunks.sizes(), gen);
  auto ab = schedule_.alpha_bar.index_select(0, t).view({B, 1, 1});
  auto x = torch::sqrt(ab) * chunks + torch::sqrt(1 - ab) * noise;  // q-sampling (paper Eq. 3)
  const auto target = config_.prediction == "sample" ? chunks : noise;
  auto loss = torch::mse_loss(denoise(x, t, z), target);
  if (config_.aux_weight > 0)
    loss = loss + config_.aux_weight * torch::mse_loss(aux_head_->forward(z).view_as(chunks), chunks);
  if (target_loss.defined()) loss = loss + config_.target_weight * target_loss;
  return loss;
}

torch::Tensor PolicyNetImpl::target(const torch::Tensor& z) {
  if (!target_head_) throw std::logic_error("policy: target() of a model without the target head");
  return target_head_->forward(z);
}

torch::Tensor PolicyNetImpl::sample(const torch::Tensor& images, const torch::Tensor& words, const torch::Tensor& state,
                                    torch::Generator& gen) {
  return sample(cognition(images, words, state), gen);
}

torch::Tensor PolicyNetImpl::sample(const torch::Tensor& z, torch::Generator& gen) {
  const auto B = z.size(0);
  auto x = torch::randn({B, config_.horizon, 7}, gen);
  const int T = schedule_.timesteps, steps = std::max(1, config_.sample_steps);
  // DDIM (eta = 0) on an evenly spaced subsequence of the training timesteps.
  std::vector<int> ts;
  for (int i = 0; i < steps; ++i) ts.push_back(T - 1 - (i * T) / steps);
  for (std::size_t i = 0; i < ts.size(); ++i) {
    const int t = ts[i];
    const float ab = schedule_.alpha_bar[t].item<float>();
    const float ab_prev = i + 1 < ts.size() ? schedule_.alpha_bar[ts[i + 1]].item<float>() : 1.0f;
    auto out = denoise(x, torch::full({B}, t, torch::kInt64), z);
    torch::Tensor x0, eps;
    if (config_.prediction == "sample") {
      x0 = out.clamp(-1.5, 1.5);
      eps = (x - std::sqrt(ab) * x0) / std::sqrt(1 - ab);
    } else {
      eps = out;
      x0 = ((x - std::sqrt(1 - ab) * eps) / std::sqrt(ab)).clamp(-1.5, 1.5);
    }
    x = std::sqrt(ab_prev) * x0 + std::sqrt(1 - ab_prev) * eps;
  }
  return x;
}

}  // namespace fpc::learn
