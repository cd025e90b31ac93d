#pragma once
// What ablate and sweep share: the sequences an experiment runs on (the synthetic presets,
// synthesised once into OUT/sequences/<tier>/<preset> and reused, and real sequences by path),
// the flags that choose them, and the means over sequences their tables report.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app.h"
#include "nslslam/core/enum_names.h"
#include "nslslam/synth/synthesizer.h"
#include "run_matrix.h"

namespace nsl::app {

// What tracking aligns against in every run of the experiment (mapping.enabled).
enum class MapTarget { kDepth, kGaussian };

}  // namespace nsl::app

namespace nsl {
template <>
struct EnumNames<app::MapTarget> {
  static constexpr std::pair<app::MapTarget, const char*> kNames[] = {
      {app::MapTarget::kDepth, "depth"}, {app::MapTarget::kGaussian, "gaussian"}};
};
}  // namespace nsl

namespace nsl::app {

struct ExperimentOptions {
  std::vector<std::string> presets;    // synth::PresetNames() entries, synthesised
  std::vector<std::string> sequences;  // sequence folders, run as they are
  synth::Realism tier = synth::Realism::kEasy;
  // The presets' length and size: 120 frames as benchmarks/ablation.sh had, at the paper's
  // 848x480 (60 hand-held frames: 8 presets x 5 rows took 22 min on 2 loaded cores with the
  // depth target). Real sequences run all their frames (or pipeline.max_frames).
  int frames = 120;
  int width = 848, height = 480;
  std::string depth = "sgm";  // a depth source name, as `run --depth`
  // The paper's ablation tracks against its Gaussian map.
  MapTarget target = MapTarget::kGaussian;
  std::string out;
  Shard shard;
  bool summarize = false;

  // Throws nsl::Error naming the flag of a bad value.
  void Validate() const;
};

// The text of the shared flags, as given; ToOptions turns them into ExperimentOptions.
struct ExperimentFlags {
  ExperimentFlags();  // the text of ExperimentOptions' defaults
  std::string presets, tier, size, depth, target, out, shard;
  std::vector<std::string> sequences;
  int frames = 0;
  bool summarize = false;

  // --presets (comma list or all; without --presets and --sequence: all), --sequence,
  // --tier, --frames, --size, --depth, --target, --out, --shard, --summarize.
  void AddTo(CLI::App* cmd);
  // Parses and validates; errors name the flag.
  ExperimentOptions ToOptions() const;
};

// One sequence of the experiment: its result folders are OUT/runs/<name>/.
struct ExperimentSequence {
  std::string name;  // the preset, or the sequence folder's name
  std::string path;
  bool preset = false;
};

// The experiment's sequences, presets first; refuses two with one name.
std::vector<ExperimentSequence> ExperimentSequences(const ExperimentOptions& o);

// Refuses a depth source that this build lacks (one line naming --depth), before any run.
void RequireDepthSource(const Context& ctx, const std::string& depth);

// Synthesises each preset of `sequences` that `needed` marks and OUT/sequences lacks, or holds
// with another frame count or size (seed 0, the presets' default; the tier's realism; the
// context's synth options). A sequence that opens with the requested frames and size is reused.
// A fresh sequence is written under a temporary name and renamed into place, so shards that
// need one preset at once never read a half-written one.
void PrepareSequences(Context& ctx, const ExperimentOptions& o,
                      const std::vector<ExperimentSequence>& sequences,
                      const std::vector<bool>& needed);

// The --set a target means.
std::string TargetSet(MapTarget target);

// One run of an experiment: its sequence (an index into the experiment's sequences), the folder
// under OUT and the --set options beyond the target's.
struct ExperimentRun {
  size_t sequence = 0;
  std::string folder;
  std::vector<std::string> sets;
};

// Runs (or with --summarize gathers) the experiment's runs that the shard takes: refuses a depth
// source this build lacks, prepares the presets those runs need, then RunMatrix with every run's
// target and `sets`. Each row comes back with "sequence" (its name), "folder" and "sets", and
// "entry", the index of its run in `runs`.
MatrixResult RunExperiment(Context& ctx, const ExperimentOptions& o, const std::string& command,
                           const std::vector<ExperimentSequence>& sequences,
                           const std::vector<ExperimentRun>& runs);

// The mean of rows[*][key] over the rows that are complete and have the number; `count` gets
// their number. Null when none has it.
nlohmann::json MeanOf(const std::vector<const nlohmann::json*>& rows, const char* key,
                      int* count = nullptr);

// The sum of the same numbers; null when none has it.
nlohmann::json SumOf(const std::vector<const nlohmann::json*>& rows, const char* key);

// The settings every experiment JSON starts with (command, tier, frames, size, depth, target,
// threads, the global --config and --set, shard, sequences).
nlohmann::json ExperimentHeader(const std::string& command, const Context& ctx,
                                const ExperimentOptions& o,
                                const std::vector<ExperimentSequence>& sequences);
// The same as one Markdown line.
std::string ExperimentSettingsLine(const Context& ctx, const ExperimentOptions& o,
                                   const std::vector<ExperimentSequence>& sequences);

// The Markdown table of every run: sequence, `label` (the run within the sequence: "row 2"),
// status, ATE first-frame and se3 (m), F-score, LOST frames, loops, feedback events, tracking
// frames/s, seconds; then each failed run's error.
std::string RunsMarkdown(const nlohmann::json& rows, const std::string& label_header,
                         const std::function<std::string(const nlohmann::json&)>& label);

}  // namespace nsl::app
