#include "runtime/sim_env.h"

#include <stdexcept>

#include "sim/oracle.h"
#include "supervisor/answer.h"

namespace fpc::runtime {

SimEnv::SimEnv(sim::Scene& scene, sim::Renderer& renderer, sim::TaskFamily family, std::uint64_t seed, bool variant,
               sim::PerturbConfig perturb)
    : scene_(scene),
      renderer_(renderer),
      task_(sim::setup_task(scene_, family, seed, variant)),
      observer_(scene_, task_),
      perturber_(perturb, seed) {}

void SimEnv::observe(const std::vector<std::string>& cameras, Observation& out) {
  const sim::World& w = scene_.world();
  out.images.resize(cameras.size());
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    int id;
    if (cameras[i] == "image_0") {
      id = w.camera_image0;
    } else if (cameras[i] == "image_1" || cameras[i] == "wrist") {
      id = w.camera_wrist;
    } else {
      throw std::invalid_argument("sim: unknown camera '" + cameras[i] + "' (image_0 or image_1)");
    }
    renderer_.render(scene_, id, image_);
    out.images[i].width = image_.width;
    out.images[i].height = image_.height;
    out.images[i].rgb = image_.rgb;
  }
  const sim::Pose p = scene_.hand();
  out.pose = {p.x, p.y, p.z, p.yaw};
  out.state = scene_.state();
}

void SimEnv::step(const Action& action) {
  scene_.step(action);
  sim::update_metrics(scene_, task_, t_++, metrics_);
  observer_.observe(scene_);
  reading_.reset();  // a step after the end: read again at the next end
}

void SimEnv::end_episode(bool stopped) {
  reading_ = observer_.classify(scene_, metrics_.success, t_, task_.max_steps, stopped);
}

Workspace SimEnv::workspace() const {
  const sim::Workspace& w = scene_.world().workspace();
  Workspace b;
  b.lo = {w.x_min, w.y_min, w.z_min};
  b.hi = {w.x_max, w.y_max, w.z_max};
  return b;
}

std::array<double, 3> SimEnv::commanded_position() const {
  const sim::Pose p = scene_.hand_target();
  return {p.x, p.y, p.z};
}

bool SimEnv::disturb() {
  if (!perturber_.config().enabled()) return false;
  std::array<double, 3> offset;
  if (!perturber_.draw(offset)) return false;
  scene_.offset_target(offset[0], offset[1], offset[2]);
  scene_.settle(0.3);  // the servos carry the hand to the displaced pose
  return true;
}

namespace {

class OracleSupervisor final : public Supervisor {
 public:
  OracleSupervisor(const SimEnv& env, const LanguageConfig& language) : env_(env), language_(language) {}
  SupervisorReply ask(const SupervisorQuery& q) override {
    SupervisorReply r;
    r.ok = true;
    r.text = render_answer(sim::oracle_answer(env_.scene(), env_.task(), q.event, language_), language_);
    return r;
  }

 private:
  const SimEnv& env_;
  LanguageConfig language_;
};

class ExpertPolicy final : public learn::PolicyBackend {
 public:
  ExpertPolicy(const SimEnv& env, int horizon, double noise, std::uint64_t seed)
      : env_(env), expert_(env.task(), make_config(noise), seed), horizon_(horizon) {}
  std::vector<Action> predict(const learn::PolicyObservation&, std::uint64_t) override {
    std::vector<Action> chunk(static_cast<std::size_t>(horizon_));
    chunk[0] = expert_.act(env_.scene());
    for (int k = 1; k < horizon_; ++k) chunk[static_cast<std::size_t>(k)] = chunk[0];  // constant velocity
    return chunk;
  }
  int horizon() const override { return horizon_; }
  std::vector<std::string> cameras() const override { return {}; }

 private:
  static sim::ExpertConfig make_config(double noise) {
    sim::ExpertConfig c;
    c.noise = noise;
    return c;
  }
  const SimEnv& env_;
  sim::Expert expert_;
  int horizon_;
};

}  // namespace

std::unique_ptr<Supervisor> make_oracle_supervisor(const SimEnv& env, const LanguageConfig& language) {
  return std::make_unique<OracleSupervisor>(env, language);
}

std::unique_ptr<learn::PolicyBackend> make_expert_policy(const SimEnv& env, int horizon, double noise,
                                                         std::uint64_t seed) {
  if (horizon < 1) throw std::invalid_argument("expert policy: horizon must be >= 1");
  return std::make_unique<ExpertPolicy>(env, horizon, noise, seed);
}

}  // namespace fpc::runtime
