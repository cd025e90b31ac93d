// nslslam ablate: the paper's ablation (../shared/DESIGN.md) over the presets and given sequences:
// five configurations, each adding one part of the system to the one before, every one run on
// every sequence (OUT/runs/<sequence>/row<k>), summarised as ablation.json and ablation.md with
// the paper's numbers beside ours. docs/ablation.md describes the rows and the files.

#include <algorithm>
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
namespace {

// One row of the ablation: what it adds, its --set options, and the paper's rows it stands for
// (the first-frame-aligned ATE RMSE averaged over Replica-SL's 8 scenes).
struct AblationRow {
  int number;
  const char* name;
  std::vector<const char*> sets;
  std::vector<std::pair<const char*, double>> paper;
};

const std::vector<AblationRow>& AblationRows() {
  static const std::vector<AblationRow> rows = {
      {1,
       "depth + mapper (no anchors, no backend)",
       {"tracking.anchors=false", "backend.enabled=false"},
       {{"SGM depth + mapper", 1.5460}, {"neural depth + mapper", 0.1529}}},
      {2, "+ anchors", {"tracking.anchors=true", "backend.enabled=false"}, {{"+ sparse", 0.0280}}},
      {3,
       "+ backend, no feedback",
       {"tracking.anchors=true", "backend.enabled=true", "backend.feedback=none"},
       {{"+ BA", 0.0188}}},
      {4,
       "+ hard feedback",
       {"tracking.anchors=true", "backend.enabled=true", "backend.feedback=hard"},
       {{"+ hard feedback", 0.0265}}},
      {5,
       "+ soft feedback (the full system)",
       {"tracking.anchors=true", "backend.enabled=true", "backend.feedback=soft"},
       {{"+ soft feedback", 0.0155}}},
  };
  return rows;
}

struct AblationOptions {
  ExperimentOptions experiment;
  std::vector<int> rows = {1, 2, 3, 4, 5};

  void Validate() const {
    experiment.Validate();
    Require(!rows.empty(), "--rows must name at least one row");
    const int n = static_cast<int>(AblationRows().size());
    for (size_t k = 0; k < rows.size(); ++k) {
      Require(rows[k] >= 1 && rows[k] <= n, "--rows: row ", rows[k], " does not exist (1-", n, ")");
      Require(std::find(rows.begin(), rows.begin() + static_cast<long>(k), rows[k]) ==
                  rows.begin() + static_cast<long>(k),
              "--rows: row ", rows[k], " is named twice");
    }
  }
};

std::vector<int> ParseRows(const std::string& text) {
  std::vector<int> rows;
  std::stringstream list(text);
  for (std::string r; std::getline(list, r, ',');) {
    Require(!r.empty() && r.find_first_not_of("0123456789") == std::string::npos && r.size() < 4,
            "--rows must be row numbers separated by commas (1,2,3,4,5), got '", text, "'");
    rows.push_back(std::stoi(r));
  }
  return rows;
}

std::string JoinRows(const std::vector<int>& rows) {
  std::string text;
  for (int r : rows) text += (text.empty() ? "" : ",") + std::to_string(r);
  return text;
}

const AblationRow& RowDefinition(int number) { return AblationRows()[number - 1]; }

std::string PaperNumbers(const AblationRow& r) {
  std::ostringstream s;
  for (size_t k = 0; k < r.paper.size(); ++k)
    s << (k ? " / " : "") << FormatNumber(r.paper[k].second, 1, 4);
  return s.str();
}

std::string PaperNames(const AblationRow& r) {
  std::string s;
  for (const auto& [name, value] : r.paper) s += (s.empty() ? "" : " / ") + std::string(name);
  return s;
}

std::string Markdown(const Context& ctx, const AblationOptions& o,
                     const std::vector<ExperimentSequence>& sequences, const nlohmann::json& means,
                     const nlohmann::json& rows) {
  std::ostringstream md;
  md << "# Ablation (`nslslam ablate`)\n\n"
     << ExperimentSettingsLine(ctx, o.experiment, sequences) << "\n\n"
     << "Each row's mean over the sequences of the trajectory's ATE RMSE (m): first-frame "
        "aligned, as the paper reports, and se3-aligned; beside it the paper's means over "
        "Replica-SL's 8 scenes (`../shared/DESIGN.md`).\n\n"
     << "| row | configuration | ATE first-frame (m) | ATE se3 (m) | paper (m) | paper's row | "
        "LOST frames | runs complete |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& m : means) {
    const AblationRow& r = RowDefinition(m["row"].get<int>());
    md << "| " << r.number << " | " << r.name << " | "
       << FormatNumber(m["ate_first_frame_rmse"], 1, 4) << " | "
       << FormatNumber(m["ate_se3_rmse"], 1, 4) << " | " << PaperNumbers(r) << " | "
       << PaperNames(r) << " | " << FormatNumber(m["lost_frames"], 1, 0) << " | "
       << m["complete"].get<int>() << "/" << m["runs"].get<int>() << " |\n";
  }
  md << "\nNotes:\n\n"
     << "- The paper's first row decodes depth with SGM and its second swaps in the neural "
        "decoder, both with the mapper alone; here every row keeps one depth source (`"
     << o.experiment.depth
     << "`), so row 1 stands for the paper's first row with `--depth sgm` (its second with "
        "`--depth neural`), and rows 2-5 add what the paper's later rows add.\n"
     << "- A mean is over the runs of the row that completed (runs complete); LOST frames are "
        "summed over them.\n";
  if (o.experiment.target == MapTarget::kDepth)
    md << "- With `--target depth` the depth keyframe map moves a corrected keyframe's Gaussians "
          "rigidly under either feedback, so rows 4 and 5 differ only by the timing of the "
          "backend's thread.\n";
  // Per sequence: one line each, one column per row.
  md << "\n## ATE first-frame (m) per sequence\n\n| sequence |";
  for (int k : o.rows) md << " row " << k << " |";
  md << "\n|---|";
  for (size_t k = 0; k < o.rows.size(); ++k) md << "---|";
  md << "\n";
  for (const auto& s : sequences) {
    md << "| " << s.name << " |";
    for (int k : o.rows) {
      std::string cell = "-";
      for (const auto& r : rows)
        if (r["sequence"] == s.name && r["row"] == k)
          cell = r["status"] == "complete"
                     ? FormatNumber(r.value("ate_first_frame_rmse", nlohmann::json()), 1, 4)
                     : r["status"].get<std::string>();
      md << " " << cell << " |";
    }
    md << "\n";
  }
  md << "| mean |";
  for (const auto& m : means) md << " " << FormatNumber(m["ate_first_frame_rmse"], 1, 4) << " |";
  md << "\n\n## Every run\n\n"
     << RunsMarkdown(rows, "row", [](const nlohmann::json& r) { return Str(r["row"].get<int>()); });
  return md.str();
}

struct AblateArgs {
  ExperimentFlags experiment;
  std::string rows = JoinRows(AblationOptions{}.rows);
};

}  // namespace

void AddAblateCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "ablate",
      "the paper's ablation: rows 1 depth + mapper, 2 + anchors, 3 + backend without feedback, "
      "4 + hard feedback, 5 + soft feedback, on the presets and given sequences; writes "
      "OUT/ablation.json and OUT/ablation.md (docs/ablation.md)");
  auto a = std::make_shared<AblateArgs>();
  a->experiment.AddTo(cmd);
  cmd->add_option("--rows", a->rows, "the rows to run, comma-separated")->capture_default_str();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    AblationOptions o;
    o.experiment = a->experiment.ToOptions();
    o.rows = ParseRows(a->rows);
    o.Validate();
    const ExperimentOptions& e = o.experiment;
    const std::vector<ExperimentSequence> sequences = ExperimentSequences(e);
    // Sequence-major, so that a run's folder is runs/<sequence>/row<k>.
    std::vector<ExperimentRun> runs;
    std::vector<int> row_of;  // run -> ablation row
    for (size_t s = 0; s < sequences.size(); ++s)
      for (int k : o.rows) {
        ExperimentRun r;
        r.sequence = s;
        r.folder = (fs::path("runs") / sequences[s].name / Str("row", k)).string();
        for (const char* set : RowDefinition(k).sets) r.sets.push_back(set);
        runs.push_back(std::move(r));
        row_of.push_back(k);
      }
    MatrixResult result = RunExperiment(ctx, e, "ablate", sequences, runs);
    for (auto& row : result.rows) {
      const AblationRow& def = RowDefinition(row_of[row["entry"].get<size_t>()]);
      row["row"] = def.number;
      row["name"] = def.name;
      row.erase("entry");
    }
    nlohmann::json means = nlohmann::json::array();
    for (int k : o.rows) {
      std::vector<const nlohmann::json*> of_row;
      for (const auto& r : result.rows)
        if (r["row"] == k) of_row.push_back(&r);
      int complete = 0;
      const nlohmann::json ff = MeanOf(of_row, "ate_first_frame_rmse", &complete);
      nlohmann::json paper = nlohmann::json::array();
      for (const auto& [name, value] : RowDefinition(k).paper)
        paper.push_back({{"name", name}, {"ate_first_frame_rmse", value}});
      means.push_back({{"row", k},
                       {"name", RowDefinition(k).name},
                       {"runs", of_row.size()},
                       {"complete", complete},
                       {"ate_first_frame_rmse", ff},
                       {"ate_se3_rmse", MeanOf(of_row, "ate_se3_rmse")},
                       {"fscore", MeanOf(of_row, "fscore")},
                       {"lost_frames", SumOf(of_row, "lost_frames")},
                       {"tracking_fps", MeanOf(of_row, "tracking_fps")},
                       {"paper", paper}});
    }
    nlohmann::json report = ExperimentHeader("ablate", ctx, e, sequences);
    report["rows_run"] = o.rows;
    report["runs"] = result.rows.size();
    report["failed"] = result.failed;
    report["interrupted"] = result.interrupted;
    report["means"] = means;
    report["rows"] = result.rows;
    const std::string stem = e.shard.Stem("ablation", e.summarize);
    const fs::path out(e.out);
    WriteJsonFile((out / (stem + ".json")).string(), report);
    io::WriteFileAtomically((out / (stem + ".md")).string(),
                            Markdown(ctx, o, sequences, means, result.rows));
    PrintJson({{"command", "ablate"},
               {"runs", result.rows.size()},
               {"failed", result.failed},
               {"interrupted", result.interrupted},
               {"means", means},
               {"ablation", (out / (stem + ".json")).string()},
               {"markdown", (out / (stem + ".md")).string()}});
    ctx.exit_code = result.ExitCode();
  });
}

}  // namespace nsl::app
