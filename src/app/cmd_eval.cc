// nslslam eval ate|rpe|depth|recon|gap|consistency: evaluation with JSON on stdout.

#include <deque>
#include <filesystem>
#include <optional>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/eval/depth_consistency.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

nlohmann::json PoseJson(const SE3& T) {
  const Quat& q = T.Quaternion();
  const Vec3& t = T.Translation();
  return {{"t", {t.x(), t.y(), t.z()}}, {"q_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

// Metrics that were not measured (no pixel valid in both, or no valid ground truth) are null.
nlohmann::json DepthJson(const eval::DepthMetrics& m) {
  const auto measured = [&m](double v) { return m.measured() ? nlohmann::json(v) : nullptr; };
  return {{"rmse", measured(m.rmse)},
          {"mae", measured(m.mae)},
          {"median_abs_error", measured(m.median_abs_error)},
          {"absrel", measured(m.absrel)},
          {"delta_105", measured(m.delta_105)},
          {"delta_125", measured(m.delta_125)},
          {"valid_fraction", m.gt_count > 0 ? nlohmann::json(m.valid_fraction) : nullptr},
          {"count", m.count},
          {"gt_count", m.gt_count}};
}

// A PLY with faces is a mesh, otherwise a point cloud.
struct Geometry {
  bool is_mesh = false;
  TriangleMesh mesh;
  std::vector<Vec3> points;
};

Geometry ReadGeometry(const std::string& path) {
  const io::PlyHeader header = io::ReadPlyHeader(path);
  bool has_faces = false;
  for (const auto& e : header.elements) has_faces |= (e.name == "face" && e.count > 0);
  Geometry g;
  if (has_faces) {
    g.mesh = io::ReadTriangleMesh(path);
    g.is_mesh = true;
  } else {
    const io::PointCloud c = io::ReadPointCloud(path);
    g.points.reserve(c.points.size());
    for (const auto& p : c.points) g.points.push_back(p.cast<double>());
  }
  return g;
}

// The points of `g` read from `path` (a mesh sampled by area); errors name the file.
std::vector<Vec3> AsPoints(const Geometry& g, const std::string& path, const eval::ReconOptions& o,
                           uint64_t seed) {
  if (!g.is_mesh) return g.points;
  try {
    return eval::SampleMeshUniform(g.mesh, o.mesh_samples, seed);
  } catch (const Error& e) {
    Fail(path, ": ", e.what());
  }
}

struct EvalArgs {
  std::string gt, est, sequence, depth_dir, reference;
  std::string align;
  double scale = 0;  // 0: the sequence's (a given --scale is positive)
  std::string delta_unit;
  bool per_frame = false;
  bool per_pair = false;
  std::string common_with;
};

// `eval depth`: every frame's depth PNG in a->depth_dir against the sequence's ground truth (or
// its sensor depth), optionally on the pixels another method also has.
nlohmann::json EvalDepthDirectory(Context& ctx, const EvalArgs* a) {
  const io::Sequence seq = io::OpenSequence(a->sequence, ctx.config.sequence);
  const bool has_gt = seq.has(io::kDepthGt);
  Require(has_gt || seq.has(io::kSensorDepth), a->sequence,
          ": sequence has no depth to compare with");
  if (!has_gt) log::Warn(a->sequence, ": no depth_gt; comparing against sensor depth");
  Require(fs::is_directory(a->depth_dir), a->depth_dir, ": no such depth directory");
  const double scale = a->scale > 0 ? a->scale : seq.rig.depth_scale;
  eval::DepthMetricsAccumulator acc(ctx.config.depth_eval);
  int missing = 0;
  nlohmann::json frames = nlohmann::json::array();
  for (int i = 0; i < seq.size(); ++i) {
    const io::Frame f = seq.Load(i, has_gt ? io::kDepthGt : io::kSensorDepth);
    const DepthImage& gt = has_gt ? f.depth_gt : f.sensor_depth;
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    const std::string path = (fs::path(a->depth_dir) / name).string();
    DepthImage est;
    if (fs::exists(path)) {
      est = io::ReadDepthPng(path, scale, {gt.width(), gt.height()});
    } else {
      ++missing;
      est = DepthImage(gt.width(), gt.height(), 0.0f);  // a missing frame has no valid depth
    }
    if (!a->common_with.empty()) {
      const std::string other = (fs::path(a->common_with) / name).string();
      Require(fs::exists(other), other, ": missing (--common-with needs every frame)");
      const DepthImage o = io::ReadDepthPng(other, scale, {gt.width(), gt.height()});
      for (size_t k = 0; k < est.size(); ++k)
        if (!(o.data()[k] > 0)) est.data()[k] = 0.0f;
    }
    const eval::DepthMetrics& m = acc.Add(gt, est);
    if (a->per_frame) {
      nlohmann::json j = DepthJson(m);
      j["frame"] = i;
      frames.push_back(j);
    }
    if ((i + 1) % 100 == 0) log::Info("eval depth: ", i + 1, "/", seq.size(), " frames");
  }
  Require(missing < seq.size(), a->depth_dir, ": no depth PNG for any of the ", seq.size(),
          " frames");
  if (missing > 0)
    log::Warn(a->depth_dir, ": ", missing, " frames have no depth PNG (counted as invalid)");
  const eval::DepthSummary s = acc.Summary();
  const char* reference = has_gt ? "depth_gt" : "sensor depth";
  Require(s.pooled.gt_count > 0, a->sequence, ": its ", reference,
          " has no valid pixel (see eval.depth.min_depth, max_depth); nothing to measure");
  Require(s.pooled.measured(), a->depth_dir, ": no valid depth at any of the ", s.pooled.gt_count,
          " pixels where ", a->sequence, " has ", reference,
          a->common_with.empty() ? "" : " (on the support of --common-with " + a->common_with + ")",
          "; nothing to measure");
  nlohmann::json out = {{"metric", "depth"},
                        {"frames", s.frames},
                        {"missing_frames", missing},
                        {"reference", has_gt ? "depth_gt" : "sensor_depth"},
                        {"common_with", a->common_with},
                        {"pooled", DepthJson(s.pooled)},
                        {"frame_mean", DepthJson(s.frame_mean)}};
  if (a->per_frame) out["per_frame"] = frames;
  return out;
}

using Args = std::shared_ptr<EvalArgs>;

// Runs the comparison of trajectory `est` with `reference`; an nsl::Error from it (e.g. too few
// associated poses) is rethrown naming both files.
template <typename F>
auto Comparing(const std::string& est, const std::string& reference, F&& compare) {
  try {
    return std::forward<F>(compare)();
  } catch (const Error& e) {
    Fail(est, " vs ", reference, ": ", e.what());
  }
}

void AddAte(CLI::App* cmd, Context& ctx, const Args& a) {
  CLI::App* ate =
      cmd->add_subcommand("ate", "absolute trajectory error (TUM-compatible association)");
  ate->add_option("--gt", a->gt, "ground-truth trajectory (TUM format)")->required();
  ate->add_option("--est", a->est, "estimated trajectory (TUM format)")->required();
  ate->add_option("--align", a->align, "first-frame | se3 | sim3 (default: eval.ate.align)");
  AddConfigFlag(ate, ctx, "--max-dt", "eval.ate.max_dt",
                "max timestamp difference in s (default: eval.ate.max_dt)");
  ate->callback([&ctx, a] {
    ctx.Prepare();
    eval::AteOptions o = ctx.config.ate;
    if (!a->align.empty()) o.align = ParseNameOrFail<eval::Alignment>(a->align, "--align");
    const Trajectory gt = io::ReadTumTrajectory(a->gt);
    const Trajectory est = io::ReadTumTrajectory(a->est);
    const eval::AteResult r =
        Comparing(a->est, a->gt, [&] { return eval::ComputeAte(gt, est, o); });
    PrintJson({{"metric", "ate"},
               {"align", ToName(r.align)},
               {"pairs", r.pairs},
               {"rmse", r.rmse},
               {"mean", r.mean},
               {"median", r.median},
               {"std", r.std},
               {"min", r.min},
               {"max", r.max},
               {"scale", r.scale},
               {"max_dt", o.max_dt},
               {"gt_from_est", PoseJson(r.gt_from_est)},
               {"gt_poses", gt.size()},
               {"est_poses", est.size()}});
  });
}

void AddRpe(CLI::App* cmd, Context& ctx, const Args& a) {
  CLI::App* rpe =
      cmd->add_subcommand("rpe", "relative pose error over a fixed delta (TUM-compatible)");
  rpe->add_option("--gt", a->gt, "ground-truth trajectory (TUM format)")->required();
  rpe->add_option("--est", a->est, "estimated trajectory (TUM format)")->required();
  AddConfigFlag(rpe, ctx, "--delta", "eval.rpe.delta", "pair distance (default: eval.rpe.delta)");
  rpe->add_option("--delta-unit", a->delta_unit, "s | f | m (default: eval.rpe.delta_unit)");
  rpe->callback([&ctx, a] {
    ctx.Prepare();
    eval::RpeOptions o = ctx.config.rpe;
    if (!a->delta_unit.empty())
      o.delta_unit = ParseNameOrFail<eval::DeltaUnit>(a->delta_unit, "--delta-unit");
    const Trajectory gt = io::ReadTumTrajectory(a->gt);
    const Trajectory est = io::ReadTumTrajectory(a->est);
    const eval::RpeResult r =
        Comparing(a->est, a->gt, [&] { return eval::ComputeRpe(gt, est, o); });
    PrintJson({{"metric", "rpe"},
               {"delta", o.delta},
               {"delta_unit", ToName(o.delta_unit)},
               {"pairs", r.pairs},
               {"trans_rmse", r.trans_rmse},
               {"trans_mean", r.trans_mean},
               {"trans_median", r.trans_median},
               {"trans_max", r.trans_max},
               {"rot_rmse_deg", r.rot_rmse_deg},
               {"rot_mean_deg", r.rot_mean_deg},
               {"rot_median_deg", r.rot_median_deg},
               {"rot_max_deg", r.rot_max_deg}});
  });
}

void AddGap(CLI::App* cmd, Context& ctx, const Args& a) {
  CLI::App* gap = cmd->add_subcommand(
      "gap", "mean gap to a reference trajectory after first-frame alignment (real sequences)");
  gap->add_option("--reference", a->reference, "reference trajectory, e.g. a T265 (TUM format)")
      ->required();
  gap->add_option("--est", a->est, "estimated trajectory (TUM format)")->required();
  gap->callback([&ctx, a] {
    ctx.Prepare();
    const Trajectory reference = io::ReadTumTrajectory(a->reference);
    const Trajectory est = io::ReadTumTrajectory(a->est);
    const eval::ReferenceGapResult r = Comparing(a->est, a->reference, [&] {
      return eval::ComputeReferenceGap(reference, est, ctx.config.reference_gap);
    });
    PrintJson({{"metric", "reference_gap"},
               {"pairs", r.pairs},
               {"mean_gap", r.mean_gap},
               {"median_gap", r.median_gap},
               {"max_gap", r.max_gap},
               {"failure_gap_m", r.failure_gap_m},
               {"failed", r.failed}});
  });
}

void AddDepth(CLI::App* cmd, Context& ctx, const Args& a) {
  CLI::App* depth = cmd->add_subcommand(
      "depth", "depth metrics of estimated depth PNGs against a sequence's ground truth");
  depth->add_option("--sequence", a->sequence, "sequence directory (with depth ground truth)")
      ->required();
  depth->add_option("--depth", a->depth_dir, "directory of NNNNNN.png 16-bit depth maps")
      ->required();
  depth->add_option("--scale", a->scale, "depth PNG units per metre (default: the sequence's)")
      ->check(FiniteNumber("positive", [](double v) { return v > 0; }));
  depth->add_flag("--per-frame", a->per_frame, "include every frame's metrics in the JSON");
  depth->add_option(
      "--common-with", a->common_with,
      "another directory of depth PNGs (same scale): only pixels valid in both count, "
      "to compare two methods on the same support");
  depth->callback([&ctx, a] {
    ctx.Prepare();
    PrintJson(EvalDepthDirectory(ctx, a.get()));
  });
}

void AddRecon(CLI::App* cmd, Context& ctx, const Args& a) {
  CLI::App* recon = cmd->add_subcommand(
      "recon", "reconstruction precision/recall/F-score against a ground-truth mesh or cloud");
  recon->add_option("--gt", a->gt, "ground-truth PLY (mesh or point cloud)")->required();
  recon->add_option("--est", a->est, "estimated PLY (mesh or point cloud)")->required();
  AddConfigFlag(recon, ctx, "--threshold", "eval.recon.threshold",
                "match distance in m (default: eval.recon.threshold)");
  recon->callback([&ctx, a] {
    ctx.Prepare();
    const eval::ReconOptions& o = ctx.config.recon;
    ThreadPool pool(ctx.config.threads);
    const Geometry gt = ReadGeometry(a->gt);
    const Geometry est = ReadGeometry(a->est);
    const std::vector<Vec3> gt_pts = AsPoints(gt, a->gt, o, static_cast<uint64_t>(o.seed));
    const std::vector<Vec3> est_pts = AsPoints(est, a->est, o, static_cast<uint64_t>(o.seed) + 1);
    Require(!gt_pts.empty(), a->gt, ": the ground truth has no points; nothing to measure against");
    const eval::ReconResult r = eval::ComputeReconMetrics(est_pts, gt_pts, o, pool);
    Require(r.measured(), a->est, ": the estimate has no points; nothing to measure");
    PrintJson({{"metric", "recon"},
               {"threshold", r.threshold},
               {"precision", r.precision},
               {"recall", r.recall},
               {"fscore", r.fscore},
               {"accuracy_mean", r.accuracy_mean},
               {"accuracy_median", r.accuracy_median},
               {"completion_mean", r.completion_mean},
               {"completion_median", r.completion_median},
               {"est_points", r.est_points},
               {"gt_points", r.gt_points},
               {"gt_is_mesh", gt.is_mesh},
               {"est_is_mesh", est.is_mesh}});
  });
}

// The pose of each frame of `seq` in `t`, associated by timestamp as `eval ate` does (within
// max_dt); nullopt where none is.
std::vector<std::optional<SE3>> PosesAtFrames(const io::Sequence& seq, const Trajectory& t,
                                              double max_dt) {
  std::vector<double> frame_stamps, pose_stamps;
  for (const io::FrameFiles& f : seq.frames) frame_stamps.push_back(f.timestamp);
  for (const StampedPose& p : t) pose_stamps.push_back(p.timestamp);
  std::vector<std::optional<SE3>> out(seq.size());
  for (const eval::TimestampMatch& m : eval::AssociateTimestamps(frame_stamps, pose_stamps, max_dt))
    out[static_cast<size_t>(m.a)] = t[static_cast<size_t>(m.b)].world_from_cam;
  return out;
}

nlohmann::json AgreementJson(const eval::BaselineAgreement& s) {
  const bool measured = s.pairs > 0;
  return {{"pairs", s.pairs},
          {"median_abs_error", measured ? nlohmann::json(s.median_abs_error) : nullptr},
          {"inlier_fraction", measured ? nlohmann::json(s.inlier_fraction) : nullptr}};
}

// `eval consistency`: the agreement of the sequence's own depth images under the estimate (and
// the reference), pair by pair at each baseline; the pairs of the shortest baseline where one
// trajectory disagrees far more than the other are listed as suspect steps.
nlohmann::json EvalConsistency(Context& ctx, const EvalArgs* a) {
  const eval::ConsistencyOptions& o = ctx.config.consistency;
  const std::vector<int> baselines = o.BaselineList();
  const io::Sequence seq = io::OpenSequence(a->sequence, ctx.config.sequence);
  const bool sensor = seq.has(io::kSensorDepth);
  Require(sensor || seq.has(io::kDepthGt), a->sequence, ": the sequence has no depth images");
  const io::FramePart part = sensor ? io::kSensorDepth : io::kDepthGt;
  const double max_dt = ctx.config.ate.max_dt;
  const auto est = PosesAtFrames(seq, io::ReadTumTrajectory(a->est), max_dt);
  std::vector<std::optional<SE3>> ref(seq.size());
  std::string reference = "none";
  if (!a->reference.empty()) {
    ref = PosesAtFrames(seq, io::ReadTumTrajectory(a->reference), max_dt);
    reference = a->reference;
  } else if (!seq.groundtruth.empty()) {
    for (int i = 0; i < seq.size(); ++i) ref[i] = seq.GroundTruthPose(i);
    reference = "groundtruth";
  }
  const auto count = [](const std::vector<std::optional<SE3>>& poses) {
    return static_cast<int>(
        std::count_if(poses.begin(), poses.end(), [](const auto& p) { return p.has_value(); }));
  };
  Require(count(est) >= 2, a->est, ": fewer than 2 of its poses match a frame of ", a->sequence,
          " within eval.ate.max_dt = ", max_dt, " s");
  const bool has_ref = count(ref) >= 2;
  if (reference != "none" && !has_ref)
    Fail(reference, ": fewer than 2 of its poses match a frame of ", a->sequence);

  const size_t n_base = baselines.size();
  std::vector<std::vector<eval::PairAgreement>> est_pairs(n_base), ref_pairs(n_base);
  std::vector<nlohmann::json> per_pair(n_base, nlohmann::json::array());
  nlohmann::json ref_suspects = nlohmann::json::array(), est_suspects = nlohmann::json::array();
  std::deque<DepthImage> recent;  // frames i - baselines.back() .. i
  const PinholeCamera& camera = seq.rig.rgb;
  const auto median = [](const eval::PairAgreement& p) {
    return p.measured() ? nlohmann::json(p.median_abs_error) : nullptr;
  };
  const auto agreement = [&](const std::vector<std::optional<SE3>>& poses, int i, int j) {
    if (!poses[i] || !poses[j]) return eval::PairAgreement{};
    const DepthImage& di = recent.back();
    const DepthImage& dj = recent[recent.size() - 1 - (i - j)];
    return eval::MeasurePairAgreement(dj, di, camera, poses[j]->Inverse() * *poses[i], o);
  };
  for (int i = 0; i < seq.size(); ++i) {
    const io::Frame f = seq.Load(i, part);
    recent.push_back(sensor ? f.sensor_depth : f.depth_gt);
    if (recent.size() > static_cast<size_t>(baselines.back()) + 1) recent.pop_front();
    for (size_t k = 0; k < n_base; ++k) {
      const int j = i - baselines[k];
      if (j < 0) continue;
      const eval::PairAgreement e = agreement(est, i, j);
      est_pairs[k].push_back(e);
      const eval::PairAgreement r = has_ref ? agreement(ref, i, j) : eval::PairAgreement{};
      if (has_ref) ref_pairs[k].push_back(r);
      if (a->per_pair) {
        nlohmann::json pair = {{"frames", {j, i}}, {"estimate", median(e)}};
        if (has_ref) pair["reference"] = median(r);
        per_pair[k].push_back(pair);
      }
      if (!has_ref) continue;
      if (k != 0 || !e.measured() || !r.measured()) continue;
      const nlohmann::json pair = {
          {"frames", {j, i}}, {"estimate", e.median_abs_error}, {"reference", r.median_abs_error}};
      if (r.median_abs_error > o.suspect_factor * e.median_abs_error + o.suspect_margin)
        ref_suspects.push_back(pair);
      if (e.median_abs_error > o.suspect_factor * r.median_abs_error + o.suspect_margin)
        est_suspects.push_back(pair);
    }
    if ((i + 1) % 200 == 0) log::Info("eval consistency: ", i + 1, "/", seq.size(), " frames");
  }
  nlohmann::json rows = nlohmann::json::array();
  for (size_t k = 0; k < n_base; ++k) {
    const eval::BaselineAgreement s = eval::Summarize(baselines[k], est_pairs[k]);
    nlohmann::json row = {{"baseline", baselines[k]}, {"estimate", AgreementJson(s)}};
    if (has_ref) row["reference"] = AgreementJson(eval::Summarize(baselines[k], ref_pairs[k]));
    if (a->per_pair) row["pairs"] = per_pair[k];
    rows.push_back(row);
  }
  Require(rows[0]["estimate"]["pairs"].get<int>() > 0, a->est, ": no pair of frames ", baselines[0],
          " apart with poses shares any depth pixel; "
          "nothing to measure");
  nlohmann::json out = {
      {"metric", "depth_consistency"}, {"depth", sensor ? "sensor_depth" : "depth_gt"},
      {"frames", seq.size()},          {"estimate_poses", count(est)},
      {"reference", reference},        {"baselines", rows}};
  if (has_ref) {
    out["reference_poses"] = count(ref);
    out["reference_suspect_pairs"] = ref_suspects;
    out["estimate_suspect_pairs"] = est_suspects;
  }
  return out;
}

void AddConsistency(CLI::App* cmd, Context& ctx, const Args& a) {
  CLI::App* c = cmd->add_subcommand(
      "consistency",
      "reference-free trajectory check: agreement of the sequence's depth images moved by it");
  c->add_option("--sequence", a->sequence, "sequence directory (sensor depth or depth_gt)")
      ->required();
  c->add_option("--est", a->est, "estimated trajectory (TUM format)")->required();
  c->add_option("--reference", a->reference,
                "a trajectory to compare (TUM format; default: the sequence's ground truth)");
  c->add_flag("--per-pair", a->per_pair,
              "include every pair's median |dz| (m; null where not measured) in the JSON");
  c->callback([&ctx, a] {
    ctx.Prepare();
    PrintJson(EvalConsistency(ctx, a.get()));
  });
}

}  // namespace

void AddEvalCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "eval", "evaluate trajectories, depth and reconstructions (JSON on stdout)");
  cmd->require_subcommand(1);
  const Args a = std::make_shared<EvalArgs>();
  AddAte(cmd, ctx, a);
  AddRpe(cmd, ctx, a);
  AddGap(cmd, ctx, a);
  AddDepth(cmd, ctx, a);
  AddRecon(cmd, ctx, a);
  AddConsistency(cmd, ctx, a);
}

}  // namespace nsl::app
