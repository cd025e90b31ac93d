// nslslam run: the SLAM pipeline on a sequence (depth source -> tracking -> map -> reconstruction
// -> evaluation). Writes trajectory.txt, reconstruction.ply, gaussians.ply, timings.json,
// metrics.json (when ground truth exists) and tracking_frames.json; prints a JSON summary.

#include <chrono>
#include <filesystem>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"
#include "nslslam/pipeline/decoder_source.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

nlohmann::json AteJson(const eval::AteResult& r) {
  return {{"rmse", r.rmse}, {"mean", r.mean},   {"median", r.median},
          {"max", r.max},   {"pairs", r.pairs}, {"align", r.align}};
}

nlohmann::json FrameJson(const tracking::TrackingResult& f) {
  const Vec3& t = f.world_from_cam.Translation();
  return {{"frame", f.frame},
          {"status", tracking::ToString(f.status)},
          {"reason", f.reason},
          {"converged", f.converged},
          {"iterations", f.iterations},
          {"source_points", f.source_points},
          {"correspondences", f.correspondences},
          {"inlier_ratio", f.inlier_ratio},
          {"anchor_candidates", f.anchor_candidates},
          {"anchor_count", f.anchor_count},
          {"alpha", f.alpha},
          {"fitness_error", f.fitness_error},
          {"degenerate_directions", f.degenerate_directions},
          {"geo_weakest_ratio", f.geo_weakest_ratio},
          {"weak_view", f.weak_view},
          {"keyframe", tracking::ToString(f.keyframe)},
          {"relocalized", f.relocalized},
          {"map_version", f.map_version},
          {"t", {t.x(), t.y(), t.z()}},
          {"ms",
           {{"source", f.ms_source},
            {"target", f.ms_target},
            {"anchors", f.ms_anchors},
            {"align", f.ms_align},
            {"total", f.ms_total}}}};
}

}  // namespace

nlohmann::json RunAndWrite(Context& ctx, const RunRequest& a) {
  const auto t_all = std::chrono::steady_clock::now();
  pipeline::PipelineConfig cfg;
  cfg.pipeline = ctx.config.pipeline;
  if (!a.depth.empty()) cfg.pipeline.depth = a.depth;
  if (a.frames >= 0) cfg.pipeline.max_frames = a.frames;
  cfg.tracker = ctx.config.tracker;
  cfg.fusion = ctx.config.fusion;
  cfg.mapping = ctx.config.mapping;
  cfg.map = ctx.config.map;
  cfg.mapper = ctx.config.mapper;
  cfg.pipeline.Validate();

  ThreadPool pool(ctx.config.threads);
  const io::Sequence seq = io::OpenSequence(a.sequence, ctx.config.sequence);
  pipeline::DepthSourceRegistry registry = pipeline::DepthSourceRegistry::WithBuiltins();
  pipeline::RegisterDecoderSources(&registry, ctx.config.depth);
  std::unique_ptr<pipeline::DepthSource> depth = registry.Create(cfg.pipeline.depth, seq, pool);
  std::error_code ec;
  fs::create_directories(a.out, ec);
  Require(!ec, a.out, ": cannot create output directory (", ec.message(), ")");
  log::Info("run: ", seq.size(), " frames of ", seq.root, " (", seq.format, "), depth '",
            depth->name(), "', anchors ", cfg.tracker.tracking.anchors ? "on" : "off");

  pipeline::PipelineCallbacks cb;
  cb.progress = ProgressLogger("run");
  const pipeline::PipelineResult res = pipeline::RunPipeline(seq, *depth, cfg, pool, cb);

  auto t = std::chrono::steady_clock::now();
  const fs::path out(a.out);
  io::WriteTumTrajectory((out / "trajectory.txt").string(), res.trajectory,
                         "nslslam run: world_from_rgb, depth " + res.depth_source);
  io::WritePointCloud((out / "reconstruction.ply").string(), res.reconstruction, true);
  io::WriteGaussians((out / "gaussians.ply").string(), pipeline::ToGaussianCloud(res.gaussians));
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : res.frames) frames.push_back(FrameJson(f));
  WriteJsonFile((out / "tracking_frames.json").string(), frames);
  const double write_s = Seconds(t);

  t = std::chrono::steady_clock::now();
  const pipeline::RunMetrics m =
      pipeline::EvaluateRun(seq, res, ctx.config.ate, ctx.config.recon, pool);
  const double eval_s = Seconds(t);

  // Per-frame tracking averages (over frames that were aligned).
  double ms[5] = {0, 0, 0, 0, 0}, inl = 0, it = 0, anc = 0, alpha = 0, conv = 0;
  int aligned = 0;
  for (const auto& f : res.frames) {
    ms[0] += f.ms_source;
    ms[1] += f.ms_target;
    ms[2] += f.ms_anchors;
    ms[3] += f.ms_align;
    ms[4] += f.ms_total;
    if (f.status == tracking::TrackingStatus::kOk) {
      ++aligned;
      inl += f.inlier_ratio;
      it += f.iterations;
      anc += f.anchor_count;
      alpha += f.alpha;
      conv += f.converged ? 1 : 0;
    }
  }
  const double nf = std::max<double>(1, static_cast<double>(res.frames.size()));
  const double na = std::max(1, aligned);
  nlohmann::json status = nlohmann::json::array();
  for (const auto& f : res.frames) status.push_back(tracking::ToString(f.status));
  nlohmann::json tracking_summary = {{"frames", m.frames},
                                     {"lost_frames", m.lost_frames},
                                     {"lost_frame_indices", m.lost_frame_indices},
                                     {"weak_frames", m.weak_frames},
                                     {"weak_frame_indices", m.weak_frame_indices},
                                     {"keyframes", m.keyframes},
                                     {"status_counts", m.status_counts},
                                     {"aligned_frames", aligned},
                                     {"converged_fraction", conv / na},
                                     {"mean_inlier_ratio", inl / na},
                                     {"mean_iterations", it / na},
                                     {"mean_anchor_count", anc / na},
                                     {"mean_alpha", alpha / na},
                                     {"anchors", cfg.tracker.tracking.anchors},
                                     {"status", status}};
  nlohmann::json metrics = {{"sequence", seq.root},
                            {"format", seq.format},
                            {"depth_source", res.depth_source},
                            {"frames", res.frames.size()},
                            {"tracking", tracking_summary}};
  if (m.has_groundtruth) {
    metrics["ate"] = {{"first_frame", AteJson(m.ate_first_frame)}, {"se3", AteJson(m.ate_se3)}};
    metrics["ate_first_frame_rmse"] = m.ate_first_frame.rmse;
    metrics["ate_se3_rmse"] = m.ate_se3.rmse;
  }
  if (m.has_scene) {
    metrics["reconstruction"] = {{"precision", m.recon.precision},
                                 {"recall", m.recon.recall},
                                 {"fscore", m.recon.fscore},
                                 {"threshold", m.recon.threshold},
                                 {"accuracy_mean", m.recon.accuracy_mean},
                                 {"completion_mean", m.recon.completion_mean},
                                 {"est_points", m.recon.est_points},
                                 {"gt_points", m.recon.gt_points},
                                 {"scope", "whole scene.ply"}};
  }
  if (m.has_observed) {
    const eval::ReconResult& o = m.recon_observed;
    metrics["reconstruction_observed"] = {
        {"precision", o.precision},
        {"recall", o.recall},
        {"fscore", o.fscore},
        {"threshold", o.threshold},
        {"accuracy_mean", o.accuracy_mean},
        {"completion_mean", o.completion_mean},
        {"est_points", o.est_points},
        {"gt_points", o.gt_points},
        {"scope", "scene.ply samples seen by the ground-truth views"}};
  }
  metrics["map"] = {{"optimized", res.optimized_map}, {"gaussians", res.gaussians.size()}};
  if (res.optimized_map) {
    const pipeline::MapQuality& q = res.map_quality;
    metrics["map"]["keyframes"] = q.keyframes;
    metrics["map"]["steps"] = q.steps;
    metrics["map"]["psnr"] = q.psnr;
    metrics["map"]["ssim"] = q.ssim;
    metrics["map"]["depth_l1"] = q.depth_l1;
    if (q.has_depth_gt) {
      metrics["map"]["depth_vs_groundtruth"] = {
          {"rendered_mae", q.rendered_depth_mae},
          {"rendered_rmse", q.rendered_depth_rmse},
          {"rendered_median_mae", q.rendered_median_depth_mae},
          {"rendered_median_rmse", q.rendered_median_depth_rmse},
          {"rendered_mean_mae", q.rendered_mean_depth_mae},
          {"rendered_mean_rmse", q.rendered_mean_depth_rmse},
          {"input_mae", q.input_depth_mae},
          {"input_rmse", q.input_depth_rmse},
          {"compared_fraction", q.compared_fraction}};
    }
  }
  if (m.has_groundtruth || m.has_scene) WriteJsonFile((out / "metrics.json").string(), metrics);

  const double tracking_s = res.stage_seconds.at("tracking");
  nlohmann::json timings = {{"frames", res.frames.size()},
                            {"threads", pool.size()},
                            {"total_s", Seconds(t_all)},
                            {"pipeline_s", res.seconds},
                            {"write_s", write_s},
                            {"evaluation_s", eval_s},
                            {"tracking_fps", res.frames.size() / std::max(tracking_s, 1e-9)},
                            {"tracking_ms_per_frame",
                             {{"source", ms[0] / nf},
                              {"target", ms[1] / nf},
                              {"anchors", ms[2] / nf},
                              {"align", ms[3] / nf},
                              {"total", ms[4] / nf}}}};
  for (const auto& [stage, s] : res.stage_seconds) timings[stage + "_s"] = s;
  timings["peak_rss_mb"] = res.peak_rss_mb;
  nlohmann::json growth = nlohmann::json::array();
  for (const pipeline::MapGrowthSample& g : res.map_growth) {
    growth.push_back({{"frame", g.frame},
                      {"gaussians", g.gaussians},
                      {"target_gaussians", g.target_gaussians},
                      {"keyframes", g.keyframes},
                      {"keyframes_with_images", g.keyframes_with_images},
                      {"rss_mb", g.rss_mb}});
  }
  timings["map_growth"] = growth;
  WriteJsonFile((out / "timings.json").string(), timings);

  if (m.lost_frames > 0)
    log::Warn("run: ", m.lost_frames, " of ", m.frames, " frames were LOST (see metrics.json)");
  if (m.weak_frames > 0)
    log::Warn("run: ", m.weak_frames, " of ", m.frames,
              " frames were tracked in weak views: depth alone left a direction unobserved and no "
              "anchors constrained it (weak_frame_indices in metrics.json)");
  nlohmann::json summary = {{"out", a.out},
                            {"frames", res.frames.size()},
                            {"lost_frames", m.lost_frames},
                            {"weak_frames", m.weak_frames},
                            {"keyframes", m.keyframes},
                            {"gaussians", res.gaussians.size()},
                            {"reconstruction_points", res.reconstruction.size()},
                            {"tracking_fps", timings["tracking_fps"]}};
  if (m.has_groundtruth) {
    summary["ate_first_frame_rmse"] = m.ate_first_frame.rmse;
    summary["ate_se3_rmse"] = m.ate_se3.rmse;
  }
  if (m.has_scene) summary["fscore"] = m.recon.fscore;
  if (m.has_observed) summary["fscore_observed"] = m.recon_observed.fscore;
  return summary;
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
  cmd->add_option("--frames", a->frames, "process at most N frames (default: pipeline.max_frames)")
      ->check(CLI::Range(0, 100000000));
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    PrintJson(RunAndWrite(ctx, *a));
  });
}

}  // namespace nsl::app
