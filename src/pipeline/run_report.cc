#include "nslslam/pipeline/run_report.h"

#include <algorithm>
#include <cmath>

namespace nsl::pipeline {

nlohmann::json ToJson(const tracking::TrackingResult& f) {
  const Vec3& t = f.world_from_cam.Translation();
  const tracking::GicpResult& g = f.alignment;
  return {{"frame", f.frame},
          {"status", ToName(f.status)},
          {"lost_reason", ToName(f.lost_reason)},
          {"reason", f.lost_detail},
          {"converged", g.converged},
          {"iterations", g.iterations},
          {"source_points", f.source_points},
          {"correspondences", g.correspondences},
          {"inlier_ratio", g.inlier_ratio},
          {"anchor_candidates", f.anchor_candidates},
          {"anchor_count", g.anchors_used},
          {"alpha", g.alpha},
          {"fitness_error", g.fitness_rms},
          {"degenerate_directions", g.degenerate_directions},
          {"geo_weakest_ratio", g.geo_weakest_ratio},
          {"weak_view", f.weak_view},
          {"keyframe", ToName(f.keyframe)},
          {"repeated", ToName(f.repeated)},
          {"relocalized", f.relocalized},
          {"bridged", f.bridged},
          {"new_map", f.new_map},
          {"retracked", f.retracked},
          {"rgb_time_offset_ms", f.rgb_time_offset_ms},
          {"rgb_rolling_shutter_ms", f.rgb_shutter.readout * 1e3},
          {"map_version", f.map_version},
          {"t", {t.x(), t.y(), t.z()}},
          {"ms",
           {{"source", f.ms.source},
            {"target", f.ms.target},
            {"anchors", f.ms.anchors},
            {"align", f.ms.align},
            {"total", f.ms.total}}}};
}

namespace {
nlohmann::json RpeJson(const RunMetrics& m) {
  return {{"pairs", m.rpe.pairs},
          {"delta", m.rpe_delta},
          {"delta_unit", ToName(m.rpe_delta_unit)},
          {"trans_rmse", m.rpe.trans_rmse},
          {"trans_median", m.rpe.trans_median},
          {"rot_rmse_deg", m.rpe.rot_rmse_deg},
          {"rot_median_deg", m.rpe.rot_median_deg}};
}
}  // namespace

nlohmann::json ToJson(const eval::AteResult& r) {
  return {{"rmse", r.rmse}, {"mean", r.mean},   {"median", r.median},
          {"max", r.max},   {"pairs", r.pairs}, {"align", ToName(r.align)}};
}

nlohmann::json ToJson(const eval::ReconResult& r, const std::string& scope) {
  // Without estimated points the distances were not measured (null); P, R and F are 0.
  const auto measured = [&r](double v) { return r.measured() ? nlohmann::json(v) : nullptr; };
  return {{"precision", r.precision},
          {"recall", r.recall},
          {"fscore", r.fscore},
          {"threshold", r.threshold},
          {"accuracy_mean", measured(r.accuracy_mean)},
          {"completion_mean", measured(r.completion_mean)},
          {"est_points", r.est_points},
          {"gt_points", r.gt_points},
          {"scope", scope}};
}

nlohmann::json ToJson(const MapQuality& q) {
  // Without a keyframe to render nothing was measured (null).
  const auto measured = [&q](double v) { return q.keyframes > 0 ? nlohmann::json(v) : nullptr; };
  nlohmann::json j = {{"keyframes", q.keyframes},
                      {"steps", q.steps},
                      {"psnr", measured(q.psnr)},
                      {"ssim", measured(q.ssim)},
                      {"depth_l1", measured(q.depth_l1)}};
  if (q.has_depth_gt) {
    j["depth_vs_groundtruth"] = {{"rendered_mae", q.rendered_depth_mae},
                                 {"rendered_rmse", q.rendered_depth_rmse},
                                 {"rendered_median_mae", q.rendered_median_depth_mae},
                                 {"rendered_median_rmse", q.rendered_median_depth_rmse},
                                 {"rendered_mean_mae", q.rendered_mean_depth_mae},
                                 {"rendered_mean_rmse", q.rendered_mean_depth_rmse},
                                 {"input_mae", q.input_depth_mae},
                                 {"input_rmse", q.input_depth_rmse},
                                 {"compared_fraction", q.compared_fraction}};
  }
  return j;
}

RunReport::RunReport(const io::Sequence& sequence, const PipelineResult& result,
                     const RunMetrics& metrics, bool anchors)
    : sequence_(sequence), result_(result), metrics_(metrics), anchors_(anchors) {}

nlohmann::json RunReport::TrackingSummary() const {
  // Averages over the frames that were aligned (status ok).
  double inl = 0, it = 0, anc = 0, alpha = 0, conv = 0;
  // The largest correction an accepted frame applied to its motion-model prediction.
  double max_m = 0, max_deg = 0;
  int aligned = 0, retracked = 0;
  nlohmann::json status = nlohmann::json::array();
  for (const auto& f : result_.frames) {
    status.push_back(ToName(f.status));
    if (f.status != tracking::TrackingStatus::kOk) continue;
    ++aligned;
    retracked += f.retracked.empty() ? 0 : 1;
    // A re-localised frame's pose was measured against the keyframes, not a correction of the
    // prediction (which after a loss or a jump is far off by construction).
    const SE3 correction = f.predicted.Inverse() * f.world_from_cam;
    if (!f.relocalized) {
      max_m = std::max(max_m, correction.TranslationNorm());
      max_deg = std::max(max_deg, correction.AngleDeg());
    }
    inl += f.alignment.inlier_ratio;
    it += f.alignment.iterations;
    anc += f.alignment.anchors_used;
    alpha += f.alignment.alpha;
    conv += f.alignment.converged ? 1 : 0;
  }
  // Nothing aligned (a one-frame run, every frame LOST): the averages and the largest correction
  // are not measured, so they are null rather than 0.
  auto over_aligned = [aligned](double v, bool mean) -> nlohmann::json {
    if (aligned == 0) return nullptr;
    return mean ? v / aligned : v;
  };
  const RunMetrics& m = metrics_;
  return {{"frames", m.frames},
          {"lost_frames", m.lost_frames},
          {"lost_frame_indices", m.lost_frame_indices},
          {"relocalized_frames", m.relocalized_frames},
          {"bridged_frames", m.bridged_frames},
          {"new_maps", m.new_maps},
          {"joined_maps", m.joined_maps},
          {"new_map_frames", m.new_map_frames},
          {"dropped_frames", result_.dropped_frames},
          {"weak_frames", m.weak_frames},
          {"weak_frame_indices", m.weak_frame_indices},
          {"repeated_depth_frames", m.repeated_depth_frames},
          {"repeated_rgb_frames", m.repeated_rgb_frames},
          {"keyframes", m.keyframes},
          {"status_counts", m.status_counts},
          {"aligned_frames", aligned},
          {"converged_fraction", over_aligned(conv, true)},
          {"mean_inlier_ratio", over_aligned(inl, true)},
          {"mean_iterations", over_aligned(it, true)},
          {"mean_anchor_count", over_aligned(anc, true)},
          {"mean_alpha", over_aligned(alpha, true)},
          {"retracked_frames", retracked},
          {"max_applied_correction_m", over_aligned(max_m, false)},
          {"max_applied_correction_deg", over_aligned(max_deg, false)},
          // The colour-depth time offset the last frame used (estimated on line by default).
          {"rgb_time_offset_ms",
           result_.frames.empty() ? 0.0 : result_.frames.back().rgb_time_offset_ms},
          // And the colour camera's readout time (estimated on line by default).
          {"rgb_rolling_shutter_ms",
           result_.frames.empty() ? 0.0 : result_.frames.back().rgb_shutter.readout * 1e3},
          {"anchors", anchors_},
          {"status", status}};
}

nlohmann::json RunReport::Metrics() const {
  const RunMetrics& m = metrics_;
  nlohmann::json j = {{"complete", !result_.stopped_early}, {"sequence", sequence_.root},
                      {"format", sequence_.format},         {"depth_source", result_.depth_source},
                      {"frames", result_.frames.size()},    {"tracking", TrackingSummary()}};
  if (result_.stopped_early) j["stopped"] = "interrupted";
  if (m.has_groundtruth) {
    j["ate"] = {{"first_frame", ToJson(m.ate_first_frame)},
                {"se3", ToJson(m.ate_se3)},
                {"se3_tracked", m.has_ate_se3_tracked ? ToJson(m.ate_se3_tracked) : nullptr}};
    j["ate_first_frame_rmse"] = m.ate_first_frame.rmse;
    j["ate_se3_rmse"] = m.ate_se3.rmse;
  } else if (m.groundtruth_unmatched) {
    j["ate"] = nullptr;  // ground truth without associated poses: not measured
  }
  if (m.has_rpe) j["rpe"] = RpeJson(m);
  if (m.has_scene) j["reconstruction"] = ToJson(m.recon, "whole scene.ply");
  if (m.has_observed)
    j["reconstruction_observed"] =
        ToJson(m.recon_observed, "scene.ply samples seen by the ground-truth views");
  const bool optimized = result_.map_kind == MapKind::kOptimizedGaussians;
  j["map"] = {{"optimized", optimized},
              {"kind", ToName(result_.map_kind)},
              {"gaussians", result_.gaussians.size()}};
  if (result_.map_quality) j["map"].update(ToJson(*result_.map_quality));
  if (result_.reconstruction_mesh)
    j["reconstruction_mesh"] = {{"vertices", result_.reconstruction_mesh->vertices.size()},
                                {"faces", result_.reconstruction_mesh->faces.size()}};
  j["backend"] = {{"enabled", result_.backend.has_value()}};
  if (result_.backend) {
    const backend::BackendStatistics& b = *result_.backend;
    std::vector<double> ms = b.solve_ms;
    std::sort(ms.begin(), ms.end());
    j["backend"].update({{"keyframes", b.keyframes},
                         {"landmarks", b.landmarks},
                         {"observations", b.observations},
                         {"verified_pairs", b.verified_pairs},
                         {"rejected_pairs", b.rejected_pairs},
                         {"solves", b.solves},
                         {"solve_ms_median", ms.empty() ? 0.0 : ms[ms.size() / 2]},
                         {"solve_ms_max", ms.empty() ? 0.0 : ms.back()},
                         {"caller_wait_ms", b.caller_wait_ms},
                         {"loop_candidates", b.loop_candidates},
                         {"loops", b.loops},
                         {"loops_refused", b.loops_refused},
                         {"loops_unrefined", b.loops_unrefined},
                         {"feedback", ToName(result_.feedback)},
                         {"feedback_events", result_.feedback_events},
                         {"feedback_keyframes", result_.feedback_keyframes},
                         {"pose_graph_solves", b.pose_graph_ms.size()},
                         {"pose_graph_ms_max", b.pose_graph_ms.empty()
                                                   ? 0.0
                                                   : *std::max_element(b.pose_graph_ms.begin(),
                                                                       b.pose_graph_ms.end())}});
  }
  return j;
}

nlohmann::json RunReport::Unfinished(const std::string& sequence, const std::string& stopped,
                                     const std::string& error) {
  nlohmann::json j = {{"complete", false}, {"stopped", stopped}, {"sequence", sequence}};
  if (!error.empty()) j["error"] = error;
  return j;
}

nlohmann::json RunReport::Frames() const {
  nlohmann::json frames = nlohmann::json::array();
  for (const auto& f : result_.frames) frames.push_back(ToJson(f));
  return frames;
}

double RunReport::TrackingFps() const {
  const double s =
      result_.stage_seconds.count("tracking") ? result_.stage_seconds.at("tracking") : 0;
  return static_cast<double>(result_.frames.size()) / std::max(s, 1e-9);
}

nlohmann::json RunReport::Timings(const RunTimes& times) const {
  tracking::TrackingTimes sum;
  for (const auto& f : result_.frames) {
    sum.source += f.ms.source;
    sum.target += f.ms.target;
    sum.anchors += f.ms.anchors;
    sum.align += f.ms.align;
    sum.total += f.ms.total;
  }
  const double nf = std::max<double>(1, static_cast<double>(result_.frames.size()));
  nlohmann::json j = {{"frames", result_.frames.size()},
                      {"threads", times.threads},
                      {"total_s", times.total_s},
                      {"pipeline_s", result_.seconds},
                      {"write_s", times.write_s},
                      {"evaluation_s", times.evaluation_s},
                      {"tracking_fps", TrackingFps()},
                      {"tracking_ms_per_frame",
                       {{"source", sum.source / nf},
                        {"target", sum.target / nf},
                        {"anchors", sum.anchors / nf},
                        {"align", sum.align / nf},
                        {"total", sum.total / nf}}}};
  for (const auto& [stage, s] : result_.stage_seconds) j[stage + "_s"] = s;
  // The whole run's rate: frames over the frame loop (the stages overlap, so their sum exceeds
  // the loop when decoding runs ahead) and over the pipeline with its finish.
  j["loop_s"] = result_.loop_seconds;
  j["frames_per_second"] =
      static_cast<double>(result_.frames.size()) / std::max(result_.seconds, 1e-9);
  j["loop_frames_per_second"] =
      static_cast<double>(result_.frames.size()) / std::max(result_.loop_seconds, 1e-9);
  j["dropped_frames"] = result_.dropped_frames;
  if (result_.backend) {
    const std::vector<double>& ms = result_.backend->solve_ms;
    std::vector<double> sorted = ms;
    std::sort(sorted.begin(), sorted.end());
    double solve_total_ms = 0;
    for (double v : ms) solve_total_ms += v;
    j["backend_solves"] = {{"count", ms.size()},
                           {"total_s", solve_total_ms / 1e3},
                           {"median_ms", sorted.empty() ? 0.0 : sorted[sorted.size() / 2]},
                           {"max_ms", sorted.empty() ? 0.0 : sorted.back()},
                           {"caller_wait_s", result_.backend->caller_wait_ms / 1e3}};
  }
  j["peak_rss_mb"] = result_.peak_rss_mb;
  nlohmann::json growth = nlohmann::json::array();
  for (const MapGrowthSample& g : result_.map_growth) {
    growth.push_back({{"frame", g.frame},
                      {"gaussians", g.map.gaussians},
                      {"target_gaussians", g.map.target_gaussians},
                      {"keyframes", g.map.keyframes},
                      {"keyframes_with_images", g.map.keyframes_with_images},
                      {"rss_mb", g.rss_mb}});
  }
  j["map_growth"] = growth;
  return j;
}

nlohmann::json RunReport::Summary(const std::string& out_dir) const {
  const RunMetrics& m = metrics_;
  nlohmann::json j = {{"out", out_dir},
                      {"complete", !result_.stopped_early},
                      {"frames", result_.frames.size()},
                      {"lost_frames", m.lost_frames},
                      {"weak_frames", m.weak_frames},
                      {"keyframes", m.keyframes},
                      {"gaussians", result_.gaussians.size()},
                      {"reconstruction_points", result_.reconstruction.size()},
                      {"tracking_fps", TrackingFps()}};
  if (m.has_groundtruth) {
    j["ate_first_frame_rmse"] = m.ate_first_frame.rmse;
    j["ate_se3_rmse"] = m.ate_se3.rmse;
  }
  if (m.has_rpe) j["rpe"] = RpeJson(m);
  if (m.has_scene) j["fscore"] = m.recon.fscore;
  if (m.has_observed) j["fscore_observed"] = m.recon_observed.fscore;
  return j;
}

}  // namespace nsl::pipeline
