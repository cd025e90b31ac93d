// nslslam sweep: the one-factor sensitivity of the paper's Table S1 (../shared/DESIGN.md): the
// default configuration once, then each factor at two values with the others at their defaults
// (the anchor weight alpha x0.5 / x2, the keyframe window x0.5 / x1.5, the backend keyframe
// interval 3 / 8 frames, the backend keyframe motion thresholds x0.5 / x1.5), on every sequence
// (OUT/runs/<sequence>/<run>); writes sweep.json and sweep.md: each value's mean ATE and its
// change against the default. docs/ablation.md describes the factors and the files.

#include <cmath>
#include <filesystem>
#include <sstream>

#include "app.h"
#include "experiment.h"
#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/io/atomic_file.h"
#include "run_matrix.h"

namespace fs = std::filesystem;

namespace nsl::app {

// Which keyframe window the window factor varies. The paper's Table S1 varies its window at
// 10 / 30 around the backend's 20 keyframes; ours bundle-adjusts that window only with
// backend.window_ba (off by default: it cost accuracy on real data), so by default the sweep
// varies the window that acts, the tracking target's 30 keyframes, by the paper's factors.
enum class WindowFactor { kTracking, kBackend };

}  // namespace nsl::app

namespace nsl {
template <>
struct EnumNames<app::WindowFactor> {
  static constexpr std::pair<app::WindowFactor, const char*> kNames[] = {
      {app::WindowFactor::kTracking, "tracking"}, {app::WindowFactor::kBackend, "backend"}};
};
}  // namespace nsl

namespace nsl::app {
namespace {

struct SweepOptions {
  ExperimentOptions experiment;
  WindowFactor window = WindowFactor::kTracking;
  void Validate() const { experiment.Validate(); }
};

// One run configuration of the sweep: the default or one factor at one value.
struct SweepLevel {
  std::string factor;  // "default", "alpha", "window", "keyframe_interval", "motion"
  std::string level;   // "0.5x", "8", "" for the default
  std::string run;     // its result folder under runs/<sequence>/
  std::vector<std::string> sets;
  std::string value;  // what it sets, for the tables ("tracking.anchor.alpha_scale=0.5")
};

// Text of a double for --set: exact enough to parse back to the same value.
std::string Number(double v) {
  std::ostringstream s;
  s.precision(12);
  s << v;
  return s.str();
}

// The levels, from the resolved configuration (so that a --set on a factor moves its levels).
std::vector<SweepLevel> SweepLevels(const AppConfig& c, WindowFactor window) {
  std::vector<SweepLevel> levels;
  auto add = [&](const std::string& factor, const std::string& level,
                 std::vector<std::pair<std::string, std::string>> sets) {
    SweepLevel l{factor, level, factor + "_" + level, {}, ""};
    for (const auto& [key, value] : sets) {
      l.sets.push_back(key + "=" + value);
      l.value += (l.value.empty() ? "" : ", ") + key + "=" + value;
    }
    levels.push_back(std::move(l));
  };
  levels.push_back({"default", "", "default", {}, "the configuration as given"});
  for (double s : {0.5, 2.0})
    add("alpha", Number(s) + "x",
        {{"tracking.anchor.alpha_scale", Number(c.tracker.anchor.alpha_scale * s)}});
  // The window in keyframes, the paper's 10 / 30 around its 20: x0.5 and x1.5.
  for (double s : {0.5, 1.5}) {
    const bool tracking = window == WindowFactor::kTracking;
    const int base = tracking ? c.tracker.keyframes.window : c.backend.window;
    add("window", Number(s) + "x",
        {{tracking ? "tracking.keyframes.window" : "backend.window",
          Str(std::max(tracking ? 1 : 2, static_cast<int>(std::lround(base * s))))}});
  }
  // The paper's values around its (and our) 5 frames.
  for (int frames : {3, 8})
    add("keyframe_interval", Str(frames), {{"backend.min_frames", Str(frames)}});
  for (double s : {0.5, 1.5})
    add("motion", Number(s) + "x",
        {{"backend.min_translation_m", Number(c.backend.min_translation_m * s)},
         {"backend.min_rotation_deg", Number(c.backend.min_rotation_deg * s)}});
  return levels;
}

const char* FactorTitle(const std::string& factor) {
  if (factor == "alpha") return "anchor weight alpha (scale)";
  if (factor == "window") return "keyframe window";
  if (factor == "keyframe_interval") return "backend keyframe interval (frames)";
  if (factor == "motion") return "backend keyframe motion thresholds";
  return "default";
}

std::string Markdown(const Context& ctx, const SweepOptions& o,
                     const std::vector<ExperimentSequence>& sequences,
                     const std::vector<SweepLevel>& levels, const nlohmann::json& factors,
                     const nlohmann::json& rows) {
  std::ostringstream md;
  md << "# Sensitivity (`nslslam sweep`)\n\n"
     << ExperimentSettingsLine(ctx, o.experiment, sequences) << "\n\n"
     << "One factor at a time, the others at the default configuration (the full system: "
        "anchors, backend with soft feedback). Mean ATE RMSE over the sequences (m; first-frame "
        "aligned, as the paper reports, and se3-aligned); the change is the first-frame mean's "
        "against the default's over the same sequences (those where both runs completed).\n\n"
     << "| factor | value | sets | ATE first-frame (m) | change | ATE se3 (m) | runs complete |\n"
     << "|---|---|---|---|---|---|---|\n";
  for (const auto& f : factors) {
    const nlohmann::json& change = f["change_percent"];
    std::string change_text = "-";
    if (change.is_number())
      change_text = (change.get<double>() >= 0 ? "+" : "") + FormatNumber(change, 1, 1) + " %";
    md << "| " << FactorTitle(f["factor"].get<std::string>()) << " | "
       << (f["level"] == "" ? std::string("default") : f["level"].get<std::string>()) << " | "
       << f["value"].get<std::string>() << " | " << FormatNumber(f["ate_first_frame_rmse"], 1, 4)
       << " | " << change_text << " | " << FormatNumber(f["ate_se3_rmse"], 1, 4) << " | "
       << f["complete"].get<int>() << "/" << f["runs"].get<int>() << " |\n";
  }
  md << "\nNotes:\n\n";
  if (o.window == WindowFactor::kTracking)
    md << "- The window: the paper varies its window at 10 / 30 keyframes around the backend's "
          "20. Ours bundle-adjusts that window (`backend.window`) only with "
          "`backend.window_ba=true` (off by default), so this sweep varies the window that acts "
          "by default, the tracking target's latest `tracking.keyframes.window` keyframes, by "
          "the paper's factors (x0.5 / x1.5); `--window backend` varies `backend.window`.\n";
  else
    md << "- The window: `backend.window` at x0.5 / x1.5 (the paper's 10 / 30 around 20); it "
          "acts only with `backend.window_ba=true`"
       << (ctx.config.backend.window_ba ? ""
                                        : ", off in this sweep, so its rows repeat the default")
       << ".\n";
  md << "- The keyframe interval and motion thresholds are the backend keyframe's: at least "
        "`backend.min_frames` frames after the last and `backend.min_translation_m` or "
        "`backend.min_rotation_deg` of motion (both scaled together).\n"
     << "- alpha: `tracking.anchor.alpha_scale` multiplies the adaptive anchor weight "
        "clip(tr H_geo / tr H_anc).\n";
  md << "\n## ATE first-frame (m) per sequence\n\n| sequence |";
  for (const auto& l : levels) md << " " << l.run << " |";
  md << "\n|---|";
  for (size_t k = 0; k < levels.size(); ++k) md << "---|";
  md << "\n";
  for (const auto& s : sequences) {
    md << "| " << s.name << " |";
    for (const auto& l : levels) {
      std::string cell = "-";
      for (const auto& r : rows)
        if (r["sequence"] == s.name && r["run"] == l.run)
          cell = r["status"] == "complete"
                     ? FormatNumber(r.value("ate_first_frame_rmse", nlohmann::json()), 1, 4)
                     : r["status"].get<std::string>();
      md << " " << cell << " |";
    }
    md << "\n";
  }
  md << "\n## Every run\n\n"
     << RunsMarkdown(rows, "run",
                     [](const nlohmann::json& r) { return r["run"].get<std::string>(); });
  return md.str();
}

// Each level's means, and the change of its first-frame mean against the default's over the
// sequences where both completed (a failed run would otherwise move the mean by its absence).
nlohmann::json FactorMeans(const std::vector<SweepLevel>& levels, const nlohmann::json& rows) {
  auto complete_ate = [&](const std::string& seq, const std::string& run) -> const nlohmann::json* {
    for (const auto& r : rows)
      if (r["sequence"] == seq && r["run"] == run && r["status"] == "complete" &&
          r.value("ate_first_frame_rmse", nlohmann::json()).is_number())
        return &r;
    return nullptr;
  };
  nlohmann::json out = nlohmann::json::array();
  for (const SweepLevel& l : levels) {
    std::vector<const nlohmann::json*> of_level;
    for (const auto& r : rows)
      if (r["run"] == l.run) of_level.push_back(&r);
    int complete = 0;
    const nlohmann::json ff = MeanOf(of_level, "ate_first_frame_rmse", &complete);
    double level_sum = 0, default_sum = 0;
    int paired = 0;
    for (const nlohmann::json* r : of_level) {
      const std::string seq = (*r)["sequence"].get<std::string>();
      const nlohmann::json* mine = complete_ate(seq, l.run);
      const nlohmann::json* base = complete_ate(seq, "default");
      if (!mine || !base) continue;
      level_sum += (*mine)["ate_first_frame_rmse"].get<double>();
      default_sum += (*base)["ate_first_frame_rmse"].get<double>();
      ++paired;
    }
    nlohmann::json change;
    if (paired > 0 && default_sum > 0) change = 100.0 * (level_sum - default_sum) / default_sum;
    out.push_back({{"factor", l.factor},
                   {"level", l.level},
                   {"run", l.run},
                   {"value", l.value},
                   {"sets", l.sets},
                   {"runs", of_level.size()},
                   {"complete", complete},
                   {"ate_first_frame_rmse", ff},
                   {"ate_se3_rmse", MeanOf(of_level, "ate_se3_rmse")},
                   {"paired_sequences", paired},
                   {"change_percent", change}});
  }
  return out;
}

struct SweepArgs {
  ExperimentFlags experiment;
  std::string window = ToName(SweepOptions{}.window);
};

}  // namespace

void AddSweepCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "sweep",
      "the one-factor sensitivity of the paper's Table S1: the default configuration, then alpha "
      "x0.5 / x2, the keyframe window x0.5 / x1.5, the backend keyframe interval 3 / 8, its "
      "motion thresholds x0.5 / x1.5; writes OUT/sweep.json and OUT/sweep.md "
      "(docs/ablation.md)");
  auto a = std::make_shared<SweepArgs>();
  a->experiment.AddTo(cmd);
  cmd->add_option("--window", a->window,
                  ChoicesOf<WindowFactor>() +
                      ": the window the window factor varies (tracking: the tracking target's "
                      "keyframes; backend: the bundle adjustment's, which acts only with "
                      "backend.window_ba)")
      ->capture_default_str();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    SweepOptions o;
    o.experiment = a->experiment.ToOptions();
    o.window = ParseNameOrFail<WindowFactor>(a->window, "--window");
    o.Validate();
    const ExperimentOptions& e = o.experiment;
    const std::vector<ExperimentSequence> sequences = ExperimentSequences(e);
    const std::vector<SweepLevel> levels = SweepLevels(ctx.config, o.window);
    if (o.window == WindowFactor::kBackend && !ctx.config.backend.window_ba)
      log::Warn(
          "sweep: backend.window acts only with backend.window_ba=true, off here: the "
          "window's runs repeat the default");
    std::vector<ExperimentRun> runs;
    std::vector<size_t> level_of;  // run -> level
    for (size_t s = 0; s < sequences.size(); ++s)
      for (size_t l = 0; l < levels.size(); ++l) {
        ExperimentRun r;
        r.sequence = s;
        r.folder = (fs::path("runs") / sequences[s].name / levels[l].run).string();
        r.sets = levels[l].sets;
        runs.push_back(std::move(r));
        level_of.push_back(l);
      }
    MatrixResult result = RunExperiment(ctx, e, "sweep", sequences, runs);
    for (auto& row : result.rows) {
      const SweepLevel& l = levels[level_of[row["entry"].get<size_t>()]];
      row["factor"] = l.factor;
      row["level"] = l.level;
      row["run"] = l.run;
      row.erase("entry");
    }
    const nlohmann::json factors = FactorMeans(levels, result.rows);
    nlohmann::json report = ExperimentHeader("sweep", ctx, e, sequences);
    report["window"] = ToName(o.window);
    report["runs"] = result.rows.size();
    report["failed"] = result.failed;
    report["interrupted"] = result.interrupted;
    report["factors"] = factors;
    report["rows"] = result.rows;
    const std::string stem = e.shard.Stem("sweep", e.summarize);
    const fs::path out(e.out);
    WriteJsonFile((out / (stem + ".json")).string(), report);
    io::WriteFileAtomically((out / (stem + ".md")).string(),
                            Markdown(ctx, o, sequences, levels, factors, result.rows));
    PrintJson({{"command", "sweep"},
               {"runs", result.rows.size()},
               {"failed", result.failed},
               {"interrupted", result.interrupted},
               {"factors", factors},
               {"sweep", (out / (stem + ".json")).string()},
               {"markdown", (out / (stem + ".md")).string()}});
    ctx.exit_code = result.ExitCode();
  });
}

}  // namespace nsl::app
