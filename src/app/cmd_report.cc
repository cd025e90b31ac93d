// report.html (src/report) of a run: what `nslslam run` writes into its folder, and `nslslam
// report --run DIR [--out FILE]`, which writes it again from a finished run folder. The page
// shows the run's own files plus, from its sequence, the ground truth (or reference) and three
// frames (first, middle, last): IR-left, the depth the run used (decoded again with the run's
// depth source; three frames keep it cheap) and the ground-truth depth for the error map.

#include <filesystem>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace nsl::app {

namespace {

// A string field of a JSON object, "" when absent or not a string.
std::string TextOf(const nlohmann::json& j, const char* key) {
  if (!j.is_object()) return "";
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

// The frame indices of the report's rows of tracking_frames.json.
std::vector<int> ShownFrames(const nlohmann::json& frames) {
  std::vector<int> indices;
  if (!frames.is_array()) return indices;
  for (int r : ReportFrameRows(static_cast<int>(frames.size()))) {
    const nlohmann::json& f = frames[static_cast<size_t>(r)];
    indices.push_back(f.contains("frame") && f["frame"].is_number_integer() ? f["frame"].get<int>()
                                                                            : r);
  }
  return indices;
}

report::ReportFrame LoadReportFrame(const RunReportSources& s, int index) {
  const io::Sequence& seq = *s.sequence;
  report::ReportFrame f;
  f.index = index;
  if (index < 0 || index >= seq.size()) {
    f.note = "not in the sequence";
    return f;
  }
  const DepthImage* kept = nullptr;
  if (s.kept_depth && s.kept_depth->count(index)) kept = &s.kept_depth->at(index);
  unsigned parts = 0;
  if (seq.has(io::kIrLeft)) parts |= io::kIrLeft;
  if (seq.has(io::kDepthGt)) parts |= io::kDepthGt;
  if (s.depth && !kept) parts |= s.depth->parts();
  const io::Frame frame = seq.Load(index, parts);
  f.timestamp = frame.timestamp;
  f.ir_left = frame.ir_left;
  f.depth_gt = frame.depth_gt;
  if (kept)
    f.depth = *kept;
  else if (s.depth)
    f.depth = s.depth->Depth(frame);
  return f;
}

}  // namespace

std::vector<int> ReportFrameRows(int frames) {
  std::vector<int> rows;
  for (int r : {0, frames / 2, frames - 1})
    if (r >= 0 && (rows.empty() || rows.back() != r)) rows.push_back(r);
  return rows;
}

void WriteRunReport(Context& ctx, const RunReportSources& s, const std::string& path) {
  report::ReportInput in;
  in.title = s.title;
  in.metrics = s.metrics;
  in.timings = s.timings;
  in.frames = s.frames;
  in.estimate = s.trajectory;
  in.ate = ctx.config.ate;
  if (s.reconstruction) in.reconstruction = *s.reconstruction;
  if (s.sequence) {
    const io::Sequence& seq = *s.sequence;
    if (!seq.groundtruth.empty()) {
      in.reference = seq.groundtruth;
      in.reference_kind = report::ReferenceKind::kGroundTruth;
    } else if (!seq.reference.empty()) {
      in.reference = seq.reference;
      in.reference_kind = report::ReferenceKind::kReference;
    }
    for (int index : ShownFrames(s.frames)) in.images.push_back(LoadReportFrame(s, index));
    if (!s.depth)
      in.notes.push_back("The run's depth source '" + TextOf(s.metrics, "depth_source") +
                         "' is not available to this build: the frames show no depth.");
  } else {
    in.notes.push_back(
        "The run's sequence was not found: no ground truth, no frames (see metrics.json's "
        "\"sequence\").");
  }
  in.notes.insert(in.notes.end(), s.notes.begin(), s.notes.end());
  report::WriteHtmlReport(in, path, ctx.config.report);
}

void AddReportCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "report",
      "write report.html of a finished run folder (plots, metrics, frames, a 3D view; one "
      "self-contained file that works offline)");
  auto run = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  cmd->add_option("--run", *run, "a folder written by nslslam run")->required();
  cmd->add_option("--out", *out, "the HTML file (default: RUN/report.html)");
  cmd->callback([&ctx, run, out] {
    ctx.Prepare();
    const Stopwatch total;
    const fs::path dir(*run);
    const std::string metrics_path = (dir / "metrics.json").string();
    Require(fs::exists(metrics_path), metrics_path,
            ": missing (is --run a folder written by nslslam run?)");
    RunReportSources s;
    s.title = fs::absolute(dir).lexically_normal().string();
    s.metrics = ReadJsonFile(metrics_path);
    Require(s.metrics.is_object(), metrics_path, ": not a JSON object");
    const auto text = [&s](const char* key) { return TextOf(s.metrics, key); };
    const auto complete = s.metrics.find("complete");
    const std::string stopped = text("stopped");
    Require((complete != s.metrics.end() && complete->is_boolean() && complete->get<bool>()) ||
                stopped == "interrupted",
            metrics_path,
            ": the run did not finish (stopped: ", stopped.empty() ? "unknown" : stopped,
            "), so its outputs are incomplete; nothing to report");
    const std::string timings_path = (dir / "timings.json").string();
    if (fs::exists(timings_path)) s.timings = ReadJsonFile(timings_path);
    const std::string frames_path = (dir / "tracking_frames.json").string();
    if (fs::exists(frames_path)) s.frames = ReadJsonFile(frames_path);
    s.trajectory = io::ReadTumTrajectory((dir / "trajectory.txt").string());
    io::PointCloud cloud;
    const std::string cloud_path = (dir / "reconstruction.ply").string();
    if (fs::exists(cloud_path)) {
      cloud = io::ReadPointCloud(cloud_path);
      s.reconstruction = &cloud;
    }
    // The sequence and the depth source are the run's, read with this command's config (give
    // the run's --config / --set where its sequence or depth options were not the defaults).
    std::optional<io::Sequence> seq;
    std::unique_ptr<pipeline::DepthSource> depth;
    ThreadPool pool(ctx.config.threads);
    const std::string seq_dir = text("sequence");
    if (!seq_dir.empty() && fs::exists(seq_dir)) {
      seq = io::OpenSequence(seq_dir, ctx.config.sequence);
      s.sequence = &*seq;
      try {
        depth = DepthSources(ctx.config).Create(text("depth_source"), *seq, pool);
        s.depth = depth.get();
      } catch (const Error& e) {
        log::Warn("report: no depth for the frames: ", e.what());
      }
    } else {
      log::Warn("report: the run's sequence '", seq_dir,
                "' was not found: no ground truth and no frames in the report");
    }
    const std::string path = out->empty() ? (dir / "report.html").string() : *out;
    WriteRunReport(ctx, s, path);
    PrintJson({{"command", "report"},
               {"run", *run},
               {"out", path},
               {"bytes", fs::file_size(path)},
               {"seconds", total.Seconds()}});
  });
}

}  // namespace nsl::app
