#include "runtime/supervisor_eval.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/ordered_parallel.h"
#include "core/progress.h"
#include "data/failure_dataset.h"
#include "data/failure_writer.h"
#include "data/jpeg.h"
#include "supervisor/answer.h"
#include "supervisor/language_json.h"
#include "supervisor/prompt.h"

namespace fpc::runtime {

namespace fs = std::filesystem;

namespace {

struct Record {
  std::string dir, image, prompt, answer, instruction;
  std::string trigger = "gripper";  // meta.trigger (sim failures --policy --triggers), else the paper's keyframe
  GripperEvent event = GripperEvent::kClose;
  Answer reference;
};

std::vector<Record> load_records(const std::vector<std::string>& dirs, const LanguageConfig& lang) {
  std::vector<Record> out;
  for (const std::string& dir : dirs) {
    const std::string path = (fs::path(dir) / kFailureJsonl).string();
    std::ifstream in(path);
    if (!in) throw DataError("'" + path + "': cannot open (not a gen-data / sim failures output)");
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      const std::string where = "'" + path + "' line " + std::to_string(n);
      Record r;
      r.dir = dir;
      try {
        const nlohmann::json j = nlohmann::json::parse(line);
        const bool sharegpt = j.contains("messages");
        const nlohmann::json& turns = sharegpt ? j.at("messages") : j.at("conversations");
        const char* text = sharegpt ? "content" : "value";
        r.prompt = turns.at(0).at(text).get<std::string>();
        r.answer = turns.at(1).at(text).get<std::string>();
        r.image = sharegpt ? j.at("images").at(0).get<std::string>() : j.at("image").get<std::string>();
        if (j.contains("meta") && j["meta"].is_object() && j["meta"].contains("trigger"))
          r.trigger = j["meta"]["trigger"].get<std::string>();
      } catch (const nlohmann::json::exception& e) {
        throw DataError(where + ": " + e.what());
      }
      if (r.prompt.rfind("<image>", 0) == 0) r.prompt.erase(0, 7);  // LLaMA-Factory's image placeholder
      if (!parse_prompt(r.prompt, r.instruction, r.event))
        throw DataError(where + ": field 'content': not an fpc supervisor prompt");
      const ParseResult p = parse_answer(r.answer, lang);
      if (!p.ok) throw DataError(where + ": answer '" + r.answer + "': " + p.error);
      r.reference = p.answer;
      out.push_back(std::move(r));
    }
  }
  if (out.empty()) throw DataError("eval-supervisor: no records in the given directories");
  return out;
}

// The area under the ROC curve of `p_no` as a score for the records whose reference is No (the
// Mann-Whitney statistic, ties counted a half): the chance that a No record outranks a Yes record.
// NaN when a score is missing or either class is absent.
double roc_auc(const std::vector<const Record*>& records, const std::vector<double>& p_no) {
  std::vector<std::pair<double, bool>> scored;  // (score, reference is No)
  for (std::size_t i = 0; i < records.size(); ++i) {
    if (!std::isfinite(p_no[i])) return std::numeric_limits<double>::quiet_NaN();
    scored.push_back({p_no[i], !records[i]->reference.approve});
  }
  std::sort(scored.begin(), scored.end());
  double no = 0, yes = 0, rank_sum = 0;  // the No records' mid-ranks, 1-based
  for (std::size_t i = 0; i < scored.size();) {
    std::size_t j = i;
    while (j < scored.size() && scored[j].first == scored[i].first) ++j;
    const double mid = (static_cast<double>(i + 1) + static_cast<double>(j)) / 2;
    for (std::size_t k = i; k < j; ++k) {
      if (scored[k].second) {
        ++no;
        rank_sum += mid;
      } else {
        ++yes;
      }
    }
    i = j;
  }
  if (no == 0 || yes == 0) return std::numeric_limits<double>::quiet_NaN();
  return (rank_sum - no * (no + 1) / 2) / (no * yes);
}

nlohmann::json number_or_null(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

// Scores of answer texts against the references (unparsable answers count as wrong). Balanced
// accuracy: the mean of the Yes records' and the No records' Yes/No accuracy (SAFE's and the
// failure-prediction literature's measure; always-Yes scores 0.5), null when a class is absent.
nlohmann::json score(const std::vector<const Record*>& records,
                     const std::function<std::string(std::size_t)>& answer_of, const LanguageConfig& lang) {
  const std::size_t N = records.size();
  int yes_no = 0, exact = 0, dir_total = 0, dir_ok = 0, mag_total = 0, mag_ok = 0, unparsable = 0;
  std::array<int, 2> right{}, total{};  // per reference class: 0 No, 1 Yes
  for (std::size_t i = 0; i < N; ++i) ++total[records[i]->reference.approve ? 1 : 0];
  for (std::size_t i = 0; i < N; ++i) {
    const std::string text = answer_of(i);
    const ParseResult p = parse_answer(text, lang);
    if (!p.ok) {
      ++unparsable;
      continue;
    }
    const Answer& ref = records[i]->reference;
    yes_no += p.answer.approve == ref.approve;
    right[ref.approve ? 1 : 0] += p.answer.approve == ref.approve;
    exact += text == records[i]->answer;
    if (ref.approve) continue;  // direction and magnitude are judged on "No" records
    for (int a = 0; a < kAxes; ++a) {
      ++dir_total;
      const AxisClause& r = ref.axes[a];
      const AxisClause& q = p.answer.axes[a];
      dir_ok += (r.present() ? r.sign : 0) == (q.present() && !p.answer.approve ? q.sign : 0);
      if (r.present()) {
        ++mag_total;
        mag_ok += q.present() && !p.answer.approve && q.sign == r.sign && q.magnitude == r.magnitude;
      }
    }
  }
  const double n = static_cast<double>(N);
  const double balanced =
      total[0] && total[1] ? (static_cast<double>(right[0]) / total[0] + static_cast<double>(right[1]) / total[1]) / 2
                           : std::numeric_limits<double>::quiet_NaN();
  return {{"yes_no_accuracy", yes_no / n},
          {"balanced_accuracy", number_or_null(balanced)},
          {"no_records", total[0]},
          {"no_recall", total[0] ? nlohmann::json(static_cast<double>(right[0]) / total[0]) : nlohmann::json(nullptr)},
          {"exact_match", exact / n},
          {"direction_accuracy", dir_total ? static_cast<double>(dir_ok) / dir_total : 0.0},
          {"magnitude_accuracy", mag_total ? static_cast<double>(mag_ok) / mag_total : 0.0},
          {"unparsable", unparsable}};
}

std::string file_safe(std::string s) {
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '.') c = '_';
  return s;
}

}  // namespace

std::string supervisor_model_camera(const std::string& model_dir) {
  const fs::path p = fs::path(model_dir) / "config.json";
  if (!fs::exists(p)) return "";
  const nlohmann::json j = nlohmann::json::parse(read_file(p.string()), nullptr, false);
  return j.is_object() && j.contains("camera") && j["camera"].is_string() ? j["camera"].get<std::string>() : "";
}

nlohmann::json run_supervisor_eval(const SupervisorEvalOptions& options) {
  SupervisorEvalOptions o = options;
  if (o.backend == "openai" && o.openai.model.empty()) {  // the server's own model, named in the results
    const std::vector<std::string> ids = list_models(o.openai);
    if (ids.empty()) throw std::runtime_error("GET " + o.openai.base_url + "/models lists no model; pass --model");
    o.openai.model = ids.front();
  }
  if (o.data.empty()) throw std::invalid_argument("eval-supervisor: --data is required");
  if (o.backend != "embedded" && o.backend != "openai")
    throw std::invalid_argument("eval-supervisor: --backend '" + o.backend + "': expected embedded or openai");
  if (o.concurrency < 1) throw std::invalid_argument("eval-supervisor: --concurrency must be >= 1");
  // The records' language, unless the options ask for another; an embedded supervisor must speak it.
  const LanguageConfig data_language = failure_data_language(o.data.front());
  if (same_language(o.language, LanguageConfig{})) o.language = data_language;
  if (o.backend == "embedded" && !same_language(supervisor_model_language(o.model), o.language) && !o.force)
    throw std::invalid_argument("eval-supervisor: the supervisor in '" + o.model +
                                "' answers in another language than the records (directions, clause order, "
                                "thresholds); --force to score it anyway");
  const std::vector<Record> records = load_records(o.data, o.language);

  // The camera rule: records from another camera than the supervisor was trained on score at
  // chance, and nothing else would say so.
  std::string data_camera;
  for (const std::string& d : o.data) {
    const std::string c = failure_data_camera(d);
    if (!data_camera.empty() && !c.empty() && c != data_camera)
      throw std::invalid_argument("eval-supervisor: '" + d + "' holds " + c + " images, an earlier directory " +
                                  data_camera + "; evaluate one camera at a time");
    if (data_camera.empty()) data_camera = c;
  }
  const std::string model_camera = o.backend == "embedded" ? supervisor_model_camera(o.model) : o.camera;
  if (!data_camera.empty() && !model_camera.empty() && data_camera != model_camera) {
    const std::string why = "the records are " + data_camera + " images, the supervisor was trained on " +
                            model_camera + " images (it scores at chance on another camera)";
    if (!o.force)
      throw std::invalid_argument("eval-supervisor: " + why +
                                  "; evaluate on records of its camera (sim failures --camera, gen-data --camera), "
                                  "or pass --force");
    std::cerr << "eval-supervisor: WARNING: " << why << "; going on (--force)\n";
  }

  const std::size_t N = records.size();
  std::vector<SupervisorReply> outcomes(N);
  const auto t0 = std::chrono::steady_clock::now();
  Progress progress("eval-supervisor", "records", static_cast<std::int64_t>(N));
  std::string model_name = o.backend == "embedded" ? fs::path(o.model).filename().string() : o.openai.model;
  ordered_parallel(
      static_cast<int>(N), o.concurrency,
      [&]() -> std::unique_ptr<Supervisor> {
        return o.backend == "embedded" ? make_embedded_supervisor(o.model, o.threads)
                                       : make_openai_supervisor(o.openai);
      },
      [&](std::unique_ptr<Supervisor>& s, int k) {
        const Record& r = records[static_cast<std::size_t>(k)];
        const std::string path = (fs::path(r.dir) / r.image).string();
        const std::string jpeg = read_file(path);
        SupervisorQuery q;
        q.prompt = r.prompt;
        q.instruction = r.instruction;
        q.event = r.event;
        Frame frame;
        if (o.backend == "embedded") {
          const RgbImage img = decode_jpeg(jpeg, path);
          frame = {img.width, img.height, img.pixels};
          q.image = &frame;
        } else {
          q.encoded = &jpeg;  // the record's own bytes: the server decodes what the embedded model decodes
        }
        return s->ask(q);
      },
      [&](int k, SupervisorReply&& out) {
        outcomes[static_cast<std::size_t>(k)] = std::move(out);
        progress.update(k + 1);
      });
  progress.finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::map<std::string, int> counts;
  int failed = 0;
  for (std::size_t i = 0; i < N; ++i) {
    counts[records[i].answer]++;
    failed += !outcomes[i].ok;
  }
  std::string majority;
  int best = -1;
  for (const auto& [a, n] : counts)
    if (n > best) best = n, majority = a;
  // The scores of a subset of the records (all, or one trigger's): the supervisor's (with its
  // ROC-AUC where the backend gave p_no) and always-Yes's.
  auto scores = [&](const std::vector<std::size_t>& index) {
    std::vector<const Record*> subset;
    std::vector<double> p_no;
    for (std::size_t i : index) {
      subset.push_back(&records[i]);
      p_no.push_back(outcomes[i].ok ? outcomes[i].p_no : std::numeric_limits<double>::quiet_NaN());
    }
    nlohmann::json sup = score(
        subset, [&](std::size_t k) { return outcomes[index[k]].ok ? outcomes[index[k]].text : ""; }, o.language);
    sup["roc_auc"] = number_or_null(roc_auc(subset, p_no));
    return std::pair<nlohmann::json, nlohmann::json>{
        sup, score(
                 subset, [](std::size_t) { return std::string("Yes."); }, o.language)};
  };
  std::vector<std::size_t> all(N);
  std::map<std::string, std::vector<std::size_t>> per_trigger;
  for (std::size_t i = 0; i < N; ++i) {
    all[i] = i;
    per_trigger[records[i].trigger].push_back(i);
  }
  const auto [sup, always_yes] = scores(all);
  std::vector<const Record*> every;
  for (const Record& r : records) every.push_back(&r);
  const nlohmann::json majority_score = score(
      every, [&](std::size_t) { return majority; }, o.language);
  nlohmann::json result = {{"backend", o.backend},
                           {"model", o.backend == "embedded" ? o.model : o.openai.model},
                           {"data", o.data},
                           {"records", N},
                           {"camera", {{"records", data_camera}, {"supervisor", model_camera}}},
                           {"supervisor", sup},
                           {"always_yes", always_yes},
                           {"majority_answer", majority_score},
                           {"majority_answer_text", majority},
                           {"failed_requests", failed},
                           {"concurrency", o.concurrency},
                           {"seconds", seconds},
                           {"records_per_s", N / seconds}};
  if (o.backend == "openai") result["url"] = o.openai.base_url;
  if (per_trigger.size() > 1 || !per_trigger.count("gripper")) {  // records of fpc's triggers: each apart
    nlohmann::json by = nlohmann::json::object();
    for (const auto& [trigger, index] : per_trigger) {
      const auto [t_sup, t_yes] = scores(index);
      by[trigger] = {{"records", index.size()}, {"supervisor", t_sup}, {"always_yes", t_yes}};
    }
    result["by_trigger"] = by;
  }

  std::string out = o.out;
  if (out.empty())
    out =
        (fs::path(o.data.front()) / ("eval_supervisor_" + o.backend + "_" + file_safe(model_name) + ".json")).string();
  const std::string answers = (fs::path(out).parent_path() / (fs::path(out).stem().string() + ".jsonl")).string();
  std::ostringstream jl;
  for (std::size_t i = 0; i < N; ++i) {
    const Record& r = records[i];
    const ParseResult p = parse_answer(outcomes[i].text, o.language);
    nlohmann::json row = {{"index", i},
                          {"data", r.dir},
                          {"image", r.image},
                          {"instruction", r.instruction},
                          {"event", std::string(to_string(r.event))},
                          {"trigger", r.trigger},
                          {"p_no", outcomes[i].ok ? number_or_null(outcomes[i].p_no) : nlohmann::json(nullptr)},
                          {"reference", r.answer},
                          {"answer", outcomes[i].ok ? nlohmann::json(outcomes[i].text) : nlohmann::json(nullptr)},
                          {"parsed", outcomes[i].ok && p.ok},
                          {"yes_no_correct", outcomes[i].ok && p.ok && p.answer.approve == r.reference.approve},
                          {"exact", outcomes[i].ok && outcomes[i].text == r.answer}};
    if (!outcomes[i].ok) row["error"] = outcomes[i].error;
    jl << row.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) << '\n';
  }
  if (!fs::path(out).parent_path().empty()) fs::create_directories(fs::path(out).parent_path());
  write_file_atomic(answers, jl.str());
  write_file_atomic(out, result.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  result["written_to"] = out;
  result["answers_file"] = answers;
  return result;
}

std::string resolve_supervisor_camera(const std::string& requested, const std::string& backend,
                                      const std::string& model_dir, bool force) {
  const std::string trained = backend == "embedded" ? supervisor_model_camera(model_dir) : "";
  if (requested == "auto" || requested.empty()) {
    if (backend == "embedded") return trained.empty() ? "image_1" : trained;
    return backend == "openai" ? "image_0" : "image_1";
  }
  const std::string camera = canonical_camera(requested);
  if (!trained.empty() && camera != trained) {
    const std::string why = "the supervisor in '" + model_dir + "' was trained on " + trained + " images; shown " +
                            camera + " images it answers at chance";
    if (!force) throw std::invalid_argument("--supervisor-camera " + requested + ": " + why + " (--force-camera)");
    std::cerr << "WARNING: " << why << "; going on (--force-camera)\n";
  }
  return camera;
}

LanguageConfig supervisor_model_language(const std::string& model_dir) {
  const fs::path p = fs::path(model_dir) / "config.json";
  if (!fs::exists(p)) return {};
  const nlohmann::json j = nlohmann::json::parse(read_file(p.string()), nullptr, false);
  if (!j.is_object() || !j.contains("language")) return {};
  return language_from_json(j["language"], "'" + p.string() + "'");
}

LanguageConfig resolve_supervisor_language(const LanguageConfig& requested, const std::string& backend,
                                           const std::string& model_dir) {
  if (backend != "embedded") return requested;
  const LanguageConfig model = supervisor_model_language(model_dir);
  if (same_language(requested, model) || same_language(requested, LanguageConfig{})) return model;
  throw std::invalid_argument("the supervisor in '" + model_dir + "' answers in " + to_json(model).dump() +
                              ", not in the language asked for (" + to_json(requested).dump() +
                              "): its answers would not parse. Leave --directions / --clause-order / --delta-* "
                              "out to use its own, or train it on records in that language");
}

}  // namespace fpc::runtime
