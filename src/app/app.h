#pragma once
// The nslslam command-line application: shared state and the subcommand registrars.

#include <CLI/CLI.hpp>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/decoder.h"
#include "nslslam/eval/ate.h"
#include "nslslam/eval/depth_consistency.h"
#include "nslslam/eval/depth_metrics.h"
#include "nslslam/eval/recon_metrics.h"
#include "nslslam/io/config.h"
#include "nslslam/io/sequence.h"
#include "nslslam/pipeline/pipeline.h"
#include "nslslam/report/html_report.h"
#include "nslslam/synth/synthesizer.h"

namespace nsl::app {

// Every module's options, with their defaults. Later modules add their sections here.
struct AppConfig {
  ThreadOptions threads;
  io::SequenceOptions sequence;
  eval::AteOptions ate;
  eval::RpeOptions rpe;
  eval::DepthMetricsOptions depth_eval;
  eval::ReconOptions recon;
  eval::ReferenceGapOptions reference_gap;
  eval::ConsistencyOptions consistency;
  synth::SynthOptions synth;
  synth::SlModelOptions synth_sl;
  depth::DepthOptions depth;
  pipeline::PipelineOptions pipeline;
  pipeline::MapChoice mapping;
  gsmap::MapOptions map;
  gsmap::MapperOptions mapper;
  recon::FusionOptions fusion;
  tracking::TrackerConfig tracker;
  backend::BackendOptions backend;
  report::ReportOptions report;

  std::vector<config::Section> Sections();
};

// A command's flag that stands for one config field (AddConfigFlag), as given.
struct ConfigFlag {
  std::string flag;   // "--max-dt"
  std::string key;    // "eval.ate.max_dt"
  std::string value;  // the text given
};

// Options every command accepts (--config, --set, --threads, --log-level), and the command's
// config flags that were given.
struct GlobalFlags {
  std::string config_file;
  std::vector<std::string> sets;
  int threads = -1;  // -1 = keep the config's value
  std::string log_level = "info";
  std::vector<ConfigFlag> config_flags;
};

struct Context {
  GlobalFlags flags;
  AppConfig config;
  // Applies --config, then --set, then --threads to `config` and validates it, then applies the
  // command's config flags one by one, validating after each so that an error names the flag.
  void ResolveConfig();
  // What every command does first: install the logger, resolve the config.
  void Prepare();
  // The exit status of a command that ended without an error but did not do all its work (run:
  // 128 + the signal that interrupted it).
  int exit_code = 0;
};

// Adds `flag` to `cmd` as a shorthand for `--set key=VALUE` (e.g. eval ate --max-dt for
// eval.ate.max_dt): when given, its value overrides the field after --config and --set (so the
// command reads it from ctx.config) and is parsed and validated like --set's; a bad value fails
// with a message naming the flag: "--max-dt: eval.ate.max_dt must be positive, got -1". Throws
// nsl::Error for a key no config section declares (a programming error).
CLI::Option* AddConfigFlag(CLI::App* cmd, Context& ctx, const std::string& flag,
                           const std::string& key, const std::string& help);

// A CLI11 check for a numeric flag without a config field: the value must be a finite number for
// which `ok` holds, described by `what` ("positive", "in [0, 1)"). Unlike CLI::PositiveNumber and
// CLI::Range it rejects NaN and infinities. The message reads "--flag: must be <what>, got 'v'".
CLI::Validator FiniteNumber(const std::string& what, std::function<bool(double)> ok);

// Prints JSON on stdout (the contract: commands that report numbers print JSON).
void PrintJson(const nlohmann::json& j);
// Creates `path` and its parents, throwing nsl::Error naming it on failure.
void CreateOutputDirectory(const std::string& path);
// Writes JSON to a file (io::WriteFileAtomically), throwing nsl::Error on failure.
void WriteJsonFile(const std::string& path, const nlohmann::json& j);
// Reads a JSON file, throwing nsl::Error naming it when it cannot be read or parsed.
nlohmann::json ReadJsonFile(const std::string& path);
// What a command calls before it writes into `dir`: removes the files an earlier run of it left
// there, those `owned` accepts and their temporaries (io::RemoveOutputs), so that none of them
// poses as a file of this run. Other files stay.
void RemovePreviousOutputs(const std::string& dir,
                           const std::function<bool(const std::string&)>& owned);
// Parses `flag`'s WIDTHxHEIGHT ("848x480"), throwing nsl::Error naming the flag.
void ParseSize(const std::string& text, const std::string& flag, int* width, int* height);
// NNNNNN.png, six digits or more: the per-frame files of depth and render.
bool IsFrameFileName(const std::string& name);

// Subcommand registrars. Each adds its subcommand to `app` and sets its callback.
void AddEvalCommand(CLI::App& app, Context& ctx);
void AddConfigCommand(CLI::App& app, Context& ctx);
void AddInfoCommand(CLI::App& app, Context& ctx);
void AddDemoCommand(CLI::App& app, Context& ctx);
void AddSynthCommand(CLI::App& app, Context& ctx);
void AddRenderCommand(CLI::App& app, Context& ctx);
void AddDepthCommand(CLI::App& app, Context& ctx);
void AddRunCommand(CLI::App& app, Context& ctx);
void AddExportCommand(CLI::App& app, Context& ctx);
void AddBatchCommand(CLI::App& app, Context& ctx);
void AddReportCommand(CLI::App& app, Context& ctx);
void AddAblateCommand(CLI::App& app, Context& ctx);
void AddSweepCommand(CLI::App& app, Context& ctx);
void AddTrainDepthCommand(CLI::App& app, Context& ctx);

// `nslslam run` on one sequence: removes the files of an earlier run from `out`, runs the
// pipeline, writes trajectory.txt, reconstruction.ply, gaussians.ply, tracking_frames.json,
// timings.json, report.html (unless report.enabled is false) and metrics.json ("complete" says
// whether the run finished; see README.md), returns the summary.
struct RunRequest {
  std::string sequence, out, depth;
  // Asked after each frame; true ends the run there with partial outputs (complete false).
  std::function<bool()> stop;
};
nlohmann::json RunAndWrite(Context& ctx, const RunRequest& request);

// Every depth source this build has (the builtins and the decoders), configured by `config`:
// the one registry run, report, ablate and sweep ask.
pipeline::DepthSourceRegistry DepthSources(const AppConfig& config);

// What report.html of a run is made of (WriteRunReport): the run's own outputs, and where
// available its sequence (ground truth or reference, three frames) and depth source (the depth of
// those frames, decoded again).
struct RunReportSources {
  std::string title;                        // the run folder
  nlohmann::json metrics, timings, frames;  // metrics.json, timings.json, tracking_frames.json
  Trajectory trajectory;
  const io::PointCloud* reconstruction = nullptr;  // null: no points in the 3D view
  const io::Sequence* sequence = nullptr;          // null: not available
  pipeline::DepthSource* depth = nullptr;          // null: the frames show no depth
  // The depth of shown frames as the run computed it (by frame index; null or a frame absent:
  // decoded again with `depth`).
  const std::map<int, DepthImage>* kept_depth = nullptr;
  std::vector<std::string> notes;  // shown at the top of the page
};
// The rows of a run's tracking_frames.json (and its frame indices, which count from 0) that the
// report shows: first, middle and last, fewer for runs of fewer frames.
std::vector<int> ReportFrameRows(int frames);
// Writes report.html (report::WriteHtmlReport, ctx.config.report) to `path`.
void WriteRunReport(Context& ctx, const RunReportSources& sources, const std::string& path);

// A progress callback (done, total) that logs every ~10 % of the work.
std::function<void(int, int)> ProgressLogger(const std::string& what);

}  // namespace nsl::app
