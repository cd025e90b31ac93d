// nslslam run: the SLAM pipeline on a sequence (depth source -> tracking -> map -> reconstruction
// -> evaluation). Writes trajectory.txt, reconstruction.ply (and with recon.mesh
// reconstruction_mesh.ply), gaussians.ply, timings.json, tracking_frames.json, report.html
// (report.enabled) and metrics.json (the run's status, "complete", and the evaluation where the
// sequence has ground truth); prints a JSON summary. SIGINT / SIGTERM stop the run at the next
// frame with partial outputs.

#include <signal.h>
#include <algorithm>
#include <array>
#include <atomic>
#include <filesystem>
#include <optional>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"
#include "nslslam/pipeline/decoder_source.h"
#include "nslslam/pipeline/run_report.h"
#include "signals.h"

namespace fs = std::filesystem;

namespace nsl::app {

namespace {

pipeline::PipelineConfig PipelineConfigOf(const AppConfig& c, const RunRequest& a) {
  pipeline::PipelineConfig cfg;
  cfg.pipeline = c.pipeline;
  if (!a.depth.empty()) cfg.pipeline.depth = a.depth;
  cfg.tracker = c.tracker;
  cfg.fusion = c.fusion;
  cfg.mapping = c.mapping;
  cfg.map = c.map;
  cfg.mapper = c.mapper;
  cfg.backend = c.backend;
  WithPrefix("pipeline", [&] { cfg.pipeline.Validate(); });
  return cfg;
}

// Every file a run writes: what a rerun removes before it starts.
constexpr const char* kRunOutputs[] = {
    "trajectory.txt", "reconstruction.ply",   "reconstruction_mesh.ply",
    "gaussians.ply",  "tracking_frames.json", "timings.json",
    "report.html",    "metrics.json"};

bool IsRunOutput(const std::string& name) {
  for (const char* f : kRunOutputs)
    if (name == f) return true;
  return false;
}

// A depth source that keeps the depth of the frames report.html shows, so that writing it does
// not decode them again (SGM: about 0.2 s a 848x480 frame on 2 cores; a neural decoder more).
class KeepingDepth : public pipeline::DepthSource {
 public:
  KeepingDepth(pipeline::DepthSource& inner, std::vector<int> frames)
      : inner_(inner), frames_(std::move(frames)) {}
  std::string name() const override { return inner_.name(); }
  unsigned parts() const override { return inner_.parts(); }
  DepthImage Depth(const io::Frame& frame) override {
    DepthImage d = inner_.Depth(frame);
    if (std::find(frames_.begin(), frames_.end(), frame.index) != frames_.end())
      kept_[frame.index] = d;
    return d;
  }
  const std::map<int, DepthImage>& kept() const { return kept_; }

 private:
  pipeline::DepthSource& inner_;
  std::vector<int> frames_;
  std::map<int, DepthImage> kept_;
};

// The run proper, once its folder holds the "running" record.
nlohmann::json RunPipelineAndWrite(Context& ctx, const RunRequest& a,
                                   const pipeline::PipelineConfig& cfg, const io::Sequence& seq,
                                   pipeline::DepthSource& depth, ThreadPool& pool,
                                   const Stopwatch& total) {
  log::Info("run: ", seq.size(), " frames of ", seq.root, " (", seq.format, "), depth '",
            depth.name(), "', anchors ", cfg.tracker.tracking.anchors ? "on" : "off");

  pipeline::PipelineCallbacks cb;
  cb.progress = ProgressLogger("run");
  cb.stop = a.stop;
  // The frames of a run that goes to its end (an interrupted one decodes its last frame again).
  const int planned = cfg.pipeline.FrameCount(seq.size());
  KeepingDepth keeping(depth,
                       ctx.config.report.enabled ? ReportFrameRows(planned) : std::vector<int>());
  const pipeline::PipelineResult res = pipeline::RunPipeline(seq, keeping, cfg, pool, cb);
  if (res.stopped_early)
    log::Warn("run: stopped after ", res.frames.size(), " of ", seq.size(),
              " frames on request; writing the partial outputs (metrics.json \"complete\": "
              "false)");

  pipeline::RunTimes times;
  times.threads = static_cast<int>(pool.size());
  Stopwatch t;
  const fs::path out(a.out);
  io::WriteTumTrajectory((out / "trajectory.txt").string(), res.trajectory,
                         "nslslam run: world_from_rgb, depth " + res.depth_source);
  io::WritePointCloud((out / "reconstruction.ply").string(), res.reconstruction, true);
  if (res.reconstruction_mesh)
    io::WriteTriangleMesh((out / "reconstruction_mesh.ply").string(), *res.reconstruction_mesh,
                          true);
  io::WriteGaussians((out / "gaussians.ply").string(), gsmap::ToGaussianCloud(res.gaussians));
  t.Restart();
  const pipeline::RunMetrics m =
      pipeline::EvaluateRun(seq, res, ctx.config.ate, ctx.config.rpe, ctx.config.recon, pool);
  times.evaluation_s = t.Seconds();

  const pipeline::RunReport report(seq, res, m, cfg.tracker.tracking.anchors);
  t.Restart();
  const nlohmann::json frames = report.Frames();
  WriteJsonFile((out / "tracking_frames.json").string(), frames);
  times.write_s = t.Seconds();
  times.total_s = total.Seconds();
  nlohmann::json timings = report.Timings(times);
  const nlohmann::json metrics = report.Metrics();
  if (ctx.config.report.enabled) {
    // The page shows the timings up to here; timings.json adds the page's own time.
    t.Restart();
    RunReportSources sources;
    sources.title = fs::absolute(out).lexically_normal().string();
    sources.metrics = metrics;
    sources.timings = timings;
    sources.frames = frames;
    sources.trajectory = res.trajectory;
    sources.reconstruction = &res.reconstruction;
    sources.sequence = &seq;
    sources.depth = &depth;
    sources.kept_depth = &keeping.kept();
    WriteRunReport(ctx, sources, (out / "report.html").string());
    timings["report_s"] = t.Seconds();
    timings["total_s"] = total.Seconds();
  }
  WriteJsonFile((out / "timings.json").string(), timings);
  // Last: it replaces the "running" record only once every other file is in place.
  WriteJsonFile((out / "metrics.json").string(), metrics);

  if (m.has_scene && !m.recon.measured())
    log::Warn(
        "run: the reconstruction is empty: precision, recall and F-score are 0, accuracy "
        "and completion not measured (null in metrics.json)");
  if (m.lost_frames > 0)
    log::Warn("run: ", m.lost_frames, " of ", m.frames, " frames were LOST (see metrics.json)");
  if (m.weak_frames > 0)
    log::Warn("run: ", m.weak_frames, " of ", m.frames,
              " frames were tracked in weak views: depth alone left a direction unobserved and no "
              "anchors constrained it (weak_frame_indices in metrics.json)");
  return report.Summary(a.out);
}

}  // namespace

pipeline::DepthSourceRegistry DepthSources(const AppConfig& config) {
  pipeline::DepthSourceRegistry registry = pipeline::DepthSourceRegistry::WithBuiltins();
  pipeline::RegisterDecoderSources(&registry, config.depth);
  return registry;
}

nlohmann::json RunAndWrite(Context& ctx, const RunRequest& a) {
  const Stopwatch total;
  const pipeline::PipelineConfig cfg = PipelineConfigOf(ctx.config, a);
  ThreadPool pool(ctx.config.threads);
  // With pipeline.prefetch the decoder runs ahead on the frame queue's thread, with workers of its
  // own: ParallelFor calls on one pool from two threads take turns, which would make decoding
  // and tracking take turns again.
  std::optional<ThreadPool> depth_pool;
  if (cfg.pipeline.prefetch > 0 && pool.size() > 1) depth_pool.emplace(pool.size());
  const io::Sequence seq = io::OpenSequence(a.sequence, ctx.config.sequence);
  std::unique_ptr<pipeline::DepthSource> depth =
      DepthSources(ctx.config).Create(cfg.pipeline.depth, seq, depth_pool ? *depth_pool : pool);
  CreateOutputDirectory(a.out);
  const fs::path out(a.out);
  RemovePreviousOutputs(a.out, IsRunOutput);
  // Until it is replaced by the finished run's, this record says that the run did not finish.
  const std::string metrics_path = (out / "metrics.json").string();
  WriteJsonFile(metrics_path, pipeline::RunReport::Unfinished(seq.root, "running"));
  try {
    return RunPipelineAndWrite(ctx, a, cfg, seq, *depth, pool, total);
  } catch (const std::exception& e) {
    try {
      WriteJsonFile(metrics_path, pipeline::RunReport::Unfinished(seq.root, "error", e.what()));
    } catch (const Error&) {
      // The "running" record stays, which marks the run as unfinished all the same; the error
      // that stopped the run is the one to report.
    }
    throw;
  }
}

void AddRunCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "run", "run the SLAM pipeline on a sequence: depth -> tracking -> map -> reconstruction");
  auto a = std::make_shared<RunRequest>();
  cmd->add_option("--sequence", a->sequence, "sequence directory (own format, TUM RGB-D, Replica)")
      ->required();
  cmd->add_option("--out", a->out, "output directory")->required();
  cmd->add_option("--depth", a->depth,
                  "depth source: gt | sensor | sgm | neural (default: pipeline.depth)");
  AddConfigFlag(cmd, ctx, "--frames", "pipeline.max_frames",
                "process at most N frames (default: pipeline.max_frames)");
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    const StopOnSignals signals;
    RunRequest request = *a;
    request.stop = StopOnSignals::Requested;
    const nlohmann::json summary = RunAndWrite(ctx, request);
    PrintJson(summary);
    if (!summary.value("complete", true)) {
      const int signal = StopOnSignals::Signal();
      ctx.exit_code = 128 + signal;
      log::Warn("run: interrupted by ", signal == SIGINT ? "SIGINT" : "SIGTERM", "; exit status ",
                ctx.exit_code);
    }
  });
}

}  // namespace nsl::app
