// fpc inspect and fpc gen-data [merge]: robot datasets in, the failure VQA dataset out.
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "apps/language_options.h"
#include "data/failure_dataset.h"
#include "data/inspect.h"
#include "data/preview.h"

namespace fpc::apps {

void add_inspect_command(CLI::App& app) {
  struct Options {
    std::string path, split, spec;
    bool json = false;
    InspectOptions inspect;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("inspect", "describe an RLDS dataset, a LeRobot dataset or an HDF5 file");
  cmd->add_option("path", o->path, "RLDS dataset (version) directory, LeRobot dataset directory or HDF5 file")
      ->required();
  cmd->add_option("--split", o->split, "split to read through (default: the first)");
  cmd->add_option("--spec", o->spec, "dataset spec for the gripper (default: guessed from the name)");
  cmd->add_flag("--json", o->json, "print JSON instead of text");
  cmd->add_flag("--decode", o->inspect.decode,
                "LeRobot: decode every video of the present episodes at each row's timestamp, as gen-data does");
  cmd->add_option("--frames-out", o->inspect.frames_out,
                  "LeRobot: write the decoded frames as PNG under DIR/<feature>/episode_N/ (implies --decode)");
  cmd->add_option("--episodes", o->inspect.episodes, "LeRobot: only these episode indices (e.g. 0-9,12)");
  cmd->callback([o] {
    const auto report = inspect_dataset(o->path, o->split, o->spec, o->inspect);
    std::cout << (o->json ? report.dump(2) + "\n" : format_inspection(report));
    // A dataset whose videos disagree with its meta (or do not decode) is reported, then refused.
    if (report.contains("video_problems") && !report["video_problems"].empty()) {
      std::cout.flush();
      std::cerr << "fpc: inspect: " << report["video_problems"].size() << " video problem(s) in '" << o->path
                << "' (listed above)\n";
      throw ExitStatus{1};
    }
  });
}

// `fpc shard-of SPEC`: the shard a --shard SPEC names, as "I N" (for job scripts).
void add_shard_of_command(CLI::App& app) {
  auto spec = std::make_shared<std::string>();
  CLI::App* cmd =
      app.add_subcommand("shard-of", "print the shard --shard SPEC names, as \"I N\" (slurm: this array task's)");
  cmd->add_option("spec", *spec, "I/N or slurm")->required();
  cmd->callback([spec] {
    const auto [i, n] = parse_shard(*spec);
    std::cout << i << " " << n << "\n";
  });
}

void add_gen_data_command(CLI::App& app) {
  struct Options {
    GenDataOptions gen;
    std::string delta = "action", format = "sharegpt", shard = "0/1";
    bool no_examples = false, no_base_frame_note = false, quiet = false, no_preview = false, skip_done = false;
    std::vector<std::string> merge_inputs;
    std::string merge_out;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("gen-data", "generate the failure prediction and correction dataset");
  cmd->add_option("--rlds", o->gen.rlds_dir, "RLDS dataset version directory");
  cmd->add_option("--hdf5", o->gen.hdf5_files, "HDF5 files (robomimic / LIBERO layout)")->expected(1, -1);
  cmd->add_option("--lerobot", o->gen.lerobot_dir, "LeRobot dataset directory (v2.0, v2.1, v3.0)");
  cmd->add_option("--episodes", o->gen.episodes, "LeRobot: only these episode indices (e.g. 0-9,12)");
  cmd->add_option("--spec", o->gen.spec, "dataset spec: bridge, fractal, libero, fpc_sim, lerobot, or a JSON file")
      ->capture_default_str();
  cmd->add_option("--split", o->gen.split, "split to read")->capture_default_str();
  cmd->add_option("--out", o->gen.out, "output directory");
  cmd->add_option("--camera", o->gen.camera, "camera (default: the spec's)");
  cmd->add_option("--delta", o->delta, "action (the paper), state (pose difference) or cumulative")
      ->capture_default_str();
  cmd->add_option("--format", o->format, "sharegpt (LLaMA-Factory / ms-swift) or qwen (Qwen2.5-VL)")
      ->capture_default_str();
  cmd->add_flag("--no-examples", o->no_examples, "prompts without example samples (the paper's ablation)");
  cmd->add_flag("!--no-correction", o->gen.corrections,
                "answers Yes./No. only, no correction clauses (the paper's \"w/o correction\" data)");
  cmd->add_flag("--no-base-frame-note", o->no_base_frame_note, "prompts without the base-frame sentence");
  cmd->add_option("--max-episodes", o->gen.max_episodes, "only the first N episodes of the split");
  cmd->add_option("--shard", o->shard,
                  "I/N: take episodes with index % N == I; slurm: I and N from the Slurm array job")
      ->capture_default_str();
  cmd->add_flag("--skip-done", o->skip_done,
                "do nothing when --out already holds a complete output of the same options and shard");
  cmd->add_flag("--skip-corrupt", o->gen.skip_corrupt, "skip bad episodes (counted in stats.json) instead of failing");
  cmd->add_flag("--check-images", o->gen.check_images,
                "decode every retained frame's image: corrupt image data behind a valid CRC is an error (or, with "
                "--skip-corrupt, a skipped episode) instead of a copied file");
  o->gen.threads = available_cores();
  cmd->add_option("--threads", o->gen.threads,
                  "RLDS: threads checking, decoding and writing episodes (the output is the same for any count)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--instruction", o->gen.instruction, "instruction for HDF5 files that have none");
  cmd->add_option("--window", o->gen.labels.window, "frames k kept before each keyframe")->capture_default_str();
  cmd->add_option("--delta-g", o->gen.labels.delta_g, "keyframe threshold on |g_t - g_{t-1}|")->capture_default_str();
  cmd->add_flag("--quiet", o->quiet, "print nothing on success");
  cmd->add_flag("--no-preview", o->no_preview, "do not write preview.svg (a contact sheet of keyframe windows)");

  CLI::App* merge = cmd->add_subcommand("merge", "join the outputs of --shard runs into one directory");
  merge->add_option("inputs", o->merge_inputs, "gen-data output directories")->required()->expected(1, -1);
  merge->add_option("--out", o->merge_out, "merged output directory")->required();
  merge->callback([o] {
    const auto stats = merge_failure_datasets(o->merge_inputs, o->merge_out);
    write_failure_preview(o->merge_out);
    std::cout << "merged " << o->merge_inputs.size() << " outputs: " << stats["retained_frames"] << " records in "
              << o->merge_out << "\n";
  });

  cmd->callback([o, cmd] {
    if (cmd->got_subcommand("merge")) return;
    if (o->gen.out.empty()) throw CLI::RequiredError("--out");
    o->gen.labels.delta = parse_delta_mode(o->delta);
    o->gen.format = parse_output_format(o->format);
    o->gen.prompt.examples = !o->no_examples;
    o->gen.prompt.base_frame_note = !o->no_base_frame_note;
    std::tie(o->gen.shard_index, o->gen.shard_count) = parse_shard(o->shard);
    if (o->skip_done) {
      const auto done = complete_failure_dataset(o->gen);
      if (!done.is_null()) {
        if (!o->quiet)
          std::cout << "gen-data: " << o->gen.out << " is complete (shard " << done["shard"].get<std::string>() << ", "
                    << done["retained_frames"] << " records): skipped\n";
        return;
      }
    }
    const auto s = generate_failure_dataset(o->gen);
    if (!o->no_preview) write_failure_preview(o->gen.out);
    if (o->quiet) return;
    std::cout << "gen-data: " << s["episodes_read"] << " episodes read (" << s["episodes_labelled"]
              << " with keyframes, " << s["episodes_skipped"] << " skipped), " << s["keyframes"] << " keyframes, "
              << s["retained_frames"] << " records (" << s["answers_yes"] << " Yes, " << s["answers_no"] << " No) -> "
              << o->gen.out << "/fpc_failure.jsonl\n";
  });
}

}  // namespace fpc::apps
