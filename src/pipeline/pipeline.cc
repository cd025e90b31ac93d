#include "nslslam/pipeline/pipeline.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <sstream>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/gsmap/losses.h"
#include "nslslam/gsmap/median_depth.h"
#include "nslslam/pipeline/gsmap_target.h"
#include "nslslam/tracking/cloud.h"

namespace nsl::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// Resident and peak resident memory of this process from /proc/self/status (MB; 0 when absent).
double ProcStatusMb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  const std::string k = std::string(key) + ":";
  while (std::getline(in, line)) {
    if (line.compare(0, k.size(), k) != 0) continue;
    std::istringstream v(line.substr(k.size()));
    double kb = 0;
    v >> kb;
    return kb / 1024.0;
  }
  return 0.0;
}

}  // namespace

void PipelineOptions::Validate() const {
  Require(!depth.empty(), "pipeline.depth must name a depth source");
  Require(max_frames >= 0, "pipeline.max_frames must be >= 0");
}

PipelineResult RunPipeline(const io::Sequence& seq, DepthSource& depth_source,
                           const PipelineConfig& cfg, ThreadPool& pool,
                           const PipelineCallbacks& cb) {
  cfg.pipeline.Validate();
  tracking::TrackerConfig tracker_config = cfg.tracker;
  if (tracker_config.anchor.depth_noise_px > 0 && tracker_config.anchor.baseline == 0) {
    // The rig's baseline; an RGB-D sequence without IR calibration (TUM, Replica) gets a
    // Kinect-like 7.5 cm, the sensor those datasets were recorded with or modelled on.
    tracker_config.anchor.baseline = seq.rig.has_ir() ? seq.rig.baseline() : 0.075;
  }
  tracker_config.Validate();
  const auto t_all = Clock::now();
  PipelineResult res;
  res.depth_source = depth_source.name();
  const PinholeCamera& cam = seq.rig.rgb;
  const int n =
      cfg.pipeline.max_frames > 0 ? std::min(cfg.pipeline.max_frames, seq.size()) : seq.size();
  Require(n >= 1, seq.root, ": the sequence has no frames");
  SE3 initial;
  if (cfg.pipeline.start_at_groundtruth) {
    if (const auto gt = seq.GroundTruthPose(0)) initial = *gt;
  }
  std::unique_ptr<tracking::KeyframeGaussianMap> interim;
  std::unique_ptr<GsMapTarget> optimized;
  if (cfg.mapping.enabled) {
    optimized = std::make_unique<GsMapTarget>(cfg.map, cfg.mapper, cfg.tracker.map,
                                              cfg.tracker.keyframes.window,
                                              cfg.tracker.source.eigen_floor, &pool);
  } else {
    interim = std::make_unique<tracking::KeyframeGaussianMap>(cfg.tracker.map,
                                                              cfg.tracker.keyframes.window, &pool);
  }
  tracking::MapTarget& map = optimized ? static_cast<tracking::MapTarget&>(*optimized)
                                       : static_cast<tracking::MapTarget&>(*interim);
  tracking::Tracker tracker(cam, tracker_config, map, pool, initial);
  recon::VoxelCloud cloud(cfg.fusion);
  const unsigned parts = depth_source.parts() | io::kRgb;
  for (const char* s : {"load", "depth", "tracking", "map", "reconstruction"})
    res.stage_seconds[s] = 0;

  bool in_weak_view = false;  // the previous frame was a weak view (warn once per stretch)
  for (int i = 0; i < n; ++i) {
    auto t = Clock::now();
    const io::Frame frame = seq.Load(i, parts);
    res.stage_seconds["load"] += Seconds(t);

    t = Clock::now();
    const DepthImage depth = depth_source.Depth(frame);
    res.stage_seconds["depth"] += Seconds(t);
    Require(depth.SameSize(cam.width, cam.height), "depth source '", depth_source.name(),
            "': frame ", i, " is ", depth.width(), "x", depth.height(), ", the RGB camera ",
            cam.width, "x", cam.height);

    t = Clock::now();
    tracking::TrackingInput in;
    in.frame = i;
    in.depth = &depth;
    in.rgb = frame.rgb.empty() ? nullptr : &frame.rgb;
    tracking::TrackingResult tr = tracker.Track(in);
    res.stage_seconds["tracking"] += Seconds(t);
    if (tr.status == tracking::TrackingStatus::kLost) {
      ++res.lost_frames;
      log::Warn("frame ", i, ": tracking LOST (", tr.reason,
                "); continuing from the motion-model prediction");
    }
    if (tr.ok() && tr.weak_view && !in_weak_view)
      log::Warn("frame ", i,
                ": weak view (depth alone leaves a direction unobserved and no anchors constrain "
                "it); the pose may drift until the view improves");
    in_weak_view = tr.ok() && tr.weak_view;

    if (tr.keyframe != tracking::KeyframeKind::kNone) {
      t = Clock::now();
      if (optimized) {
        Require(in.rgb != nullptr, seq.root, ": frame ", i,
                " has no colour image; the Gaussian map needs one (--set mapping.enabled=false)");
        optimized->AddKeyframe(i, depth, *in.rgb, cam, tr.world_from_cam);
      } else {
        interim->AddKeyframe(i, depth, in.rgb, cam, tr.world_from_cam);
      }
      ++res.keyframes;
      res.stage_seconds["map"] += Seconds(t);
      MapGrowthSample g;
      g.frame = i;
      g.target_gaussians = map.Snapshot()->gaussians.size();
      if (optimized) {
        const gsmap::MapStats st = optimized->stats();
        g.gaussians = st.gaussians;
        g.keyframes = st.keyframes;
        g.keyframes_with_images = st.keyframes_with_images;
      } else {
        g.keyframes = interim->num_keyframes();
        g.keyframes_with_images = g.keyframes;
        g.gaussians = g.target_gaussians;
      }
      g.rss_mb = ProcStatusMb("VmRSS");
      res.map_growth.push_back(g);
    }

    if (tr.ok() || cfg.pipeline.reconstruct_lost) {
      t = Clock::now();
      cloud.AddFrame(depth, in.rgb, cam, tr.world_from_cam);
      res.stage_seconds["reconstruction"] += Seconds(t);
    }
    res.trajectory.push_back(StampedPose{frame.timestamp, tr.world_from_cam});
    if (cb.on_frame) cb.on_frame(tr);
    res.frames.push_back(std::move(tr));
    if (cb.progress) cb.progress(i + 1, n);
  }
  auto t = Clock::now();
  cloud.Extract(&res.reconstruction.points, &res.reconstruction.colors);
  res.stage_seconds["reconstruction"] += Seconds(t);
  if (optimized) {
    t = Clock::now();
    optimized->Finish();
    res.stage_seconds["map"] += Seconds(t);
    res.gaussians = MapGaussians(optimized->map(), cfg.tracker.source.eigen_floor);
    res.optimized_map = true;
    res.map_quality = MeasureMapQuality(optimized->map(), pool, &seq);
  } else {
    res.gaussians = interim->AllGaussians();
  }
  MapGrowthSample last;
  last.frame = n - 1;
  last.gaussians = res.gaussians.size();
  last.target_gaussians = map.Snapshot()->gaussians.size();
  last.keyframes = res.keyframes;
  last.keyframes_with_images =
      optimized ? optimized->map().stats().keyframes_with_images : res.keyframes;
  last.rss_mb = ProcStatusMb("VmRSS");
  res.map_growth.push_back(last);
  res.peak_rss_mb = ProcStatusMb("VmHWM");
  res.seconds = Seconds(t_all);
  return res;
}

MapQuality MeasureMapQuality(const gsmap::GaussianMap& g, ThreadPool& pool,
                             const io::Sequence* seq) {
  MapQuality q;
  const bool with_gt = seq != nullptr && seq->has(io::kDepthGt);
  struct Sum {
    double abs = 0, sq = 0;
    void Add(double e) {
      abs += std::abs(e);
      sq += e * e;
    }
  } rendered, median_sum, mean_sum, input;
  size_t compared = 0, gt_pixels = 0;
  q.gaussians = g.params().size();
  q.steps = g.stats().steps;
  gsmap::Rasterizer raster;
  for (const gsmap::MapKeyframe& kf : g.keyframes()) {
    if (!kf.has_images) continue;  // dropped to bound memory
    const gsmap::RenderView view{kf.camera, kf.world_from_cam.Inverse()};
    const gsmap::RenderOutput& out = raster.Forward(g.params(), view, pool);
    q.psnr += gsmap::Psnr(out.color, kf.color);
    q.ssim += 1.0 - gsmap::SsimLoss(out.color, kf.color, nullptr);
    q.depth_l1 += gsmap::DepthL1Loss(out.depth, out.alpha, kf.depth, nullptr, nullptr);
    ++q.keyframes;
    if (with_gt && kf.frame_index >= 0 && kf.frame_index < seq->size()) {
      const DepthImage gt_full = seq->Load(kf.frame_index, io::kDepthGt).depth_gt;
      const int f = gt_full.width() / kf.camera.width;
      if (f < 1 || gt_full.width() / f != kf.camera.width) continue;
      const DepthImage gt = gsmap::DownsampleDepth(gt_full, f, g.options().block_depth_spread);
      const ImageF32 surface =
          gsmap::SurfaceDepth(g.params(), view, raster.projected(), raster.options(), pool,
                              static_cast<float>(g.options().surface_tolerance));
      const ImageF32 median =
          gsmap::MedianDepth(g.params(), view, raster.projected(), raster.options(), pool);
      for (size_t k = 0; k < gt.size(); ++k) {
        const float t = gt.data()[k];
        if (!(t > 0)) continue;
        ++gt_pixels;
        const float in = kf.depth.data()[k], a = out.alpha.data()[k];
        const float s = surface.data()[k], md = median.data()[k];
        if (!(in > 0) || !(a > 0.5f) || !(s > 0) || !(md > 0)) continue;
        rendered.Add(s - t);
        median_sum.Add(md - t);
        mean_sum.Add(out.depth.data()[k] / a - t);
        input.Add(in - t);
        ++compared;
      }
    }
  }
  if (compared > 0) {
    q.has_depth_gt = true;
    const double n = static_cast<double>(compared);
    q.rendered_depth_mae = rendered.abs / n;
    q.rendered_depth_rmse = std::sqrt(rendered.sq / n);
    q.rendered_median_depth_mae = median_sum.abs / n;
    q.rendered_median_depth_rmse = std::sqrt(median_sum.sq / n);
    q.rendered_mean_depth_mae = mean_sum.abs / n;
    q.rendered_mean_depth_rmse = std::sqrt(mean_sum.sq / n);
    q.input_depth_mae = input.abs / n;
    q.input_depth_rmse = std::sqrt(input.sq / n);
    q.compared_fraction = n / static_cast<double>(gt_pixels);
  }
  if (q.keyframes > 0) {
    q.psnr /= q.keyframes;
    q.ssim /= q.keyframes;
    q.depth_l1 /= q.keyframes;
  }
  return q;
}

RunMetrics EvaluateRun(const io::Sequence& seq, const PipelineResult& r,
                       const eval::AteOptions& ate, const eval::ReconOptions& recon,
                       ThreadPool& pool) {
  RunMetrics m;
  m.frames = static_cast<int>(r.frames.size());
  m.lost_frames = r.lost_frames;
  m.keyframes = r.keyframes;
  for (const auto& f : r.frames) {
    ++m.status_counts[tracking::ToString(f.status)];
    if (f.status == tracking::TrackingStatus::kLost) m.lost_frame_indices.push_back(f.frame);
    if (f.ok() && f.weak_view) m.weak_frame_indices.push_back(f.frame);
  }
  m.weak_frames = static_cast<int>(m.weak_frame_indices.size());
  if (!seq.groundtruth.empty() && r.trajectory.size() >= 2) {
    m.has_groundtruth = true;
    eval::AteOptions o = ate;
    o.align = "first-frame";
    m.ate_first_frame = eval::ComputeAte(seq.groundtruth, r.trajectory, o);
    o.align = "se3";
    m.ate_se3 = eval::ComputeAte(seq.groundtruth, r.trajectory, o);
  }
  if (!seq.scene_mesh.empty()) {
    m.has_scene = true;
    const io::TriangleMesh gt = io::ReadTriangleMesh(seq.scene_mesh);
    eval::TriangleMesh mesh;
    mesh.vertices.reserve(gt.vertices.size());
    for (const auto& v : gt.vertices) mesh.vertices.push_back(v.cast<double>());
    for (const auto& f : gt.faces) mesh.faces.push_back({f[0], f[1], f[2]});
    std::vector<Vec3> est;
    est.reserve(r.reconstruction.size());
    // The estimate lives in the ground truth's world when the run started at its first pose;
    // otherwise bring it there with the first-frame alignment.
    const SE3 gt_from_est = m.has_groundtruth ? m.ate_first_frame.gt_from_est : SE3();
    for (const auto& p : r.reconstruction.points) est.push_back(gt_from_est * p.cast<double>());
    m.recon = eval::ComputeReconMetrics(est, mesh, recon, pool);
    // The observed part of the scene (as evaluations cull the ground-truth mesh to what the
    // cameras saw): surface samples seen, unoccluded, by at least one ground-truth view.
    if (seq.has(io::kDepthGt) && m.has_groundtruth) {
      const std::vector<Vec3> samples =
          eval::SampleMeshUniform(mesh, recon.mesh_samples, static_cast<uint64_t>(recon.seed));
      std::vector<char> seen(samples.size(), 0);
      const PinholeCamera& cam = seq.rig.rgb;
      const int step = std::max(1, seq.size() / 60);
      for (int i = 0; i < seq.size(); i += step) {
        const auto pose = seq.GroundTruthPose(i);
        if (!pose) continue;
        const DepthImage d = seq.Load(i, io::kDepthGt).depth_gt;
        const SE3 cam_from_world = pose->Inverse();
        pool.ParallelFor(samples.size(), [&](size_t b, size_t e) {
          for (size_t k = b; k < e; ++k) {
            if (seen[k]) continue;
            const Vec3 pc = cam_from_world * samples[k];
            if (pc.z() < 0.1) continue;
            const Vec2 uv = cam.Project(pc);
            const int u = static_cast<int>(std::lround(uv.x())),
                      v = static_cast<int>(std::lround(uv.y()));
            if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;
            const float z = d(u, v);
            if (z > 0 && std::abs(z - pc.z()) < std::max(0.03, 0.02 * pc.z())) seen[k] = 1;
          }
        });
      }
      std::vector<Vec3> observed;
      for (size_t k = 0; k < samples.size(); ++k)
        if (seen[k]) observed.push_back(samples[k]);
      if (!observed.empty()) {
        m.has_observed = true;
        m.recon_observed = eval::ComputeReconMetrics(est, observed, recon, pool);
      }
    }
  }
  return m;
}

io::GaussianCloud ToGaussianCloud(const tracking::GaussianSet& g) {
  g.Validate();
  io::GaussianCloud out;
  const size_t n = g.size();
  out.positions = g.means;
  out.normals = g.normals;
  out.f_dc.resize(n);
  out.opacity_logits.resize(n);
  out.log_scales.resize(n);
  out.rotations.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f rgb = g.colors.empty() ? Eigen::Vector3f::Constant(0.5f) : g.colors[i];
    out.f_dc[i] = io::RgbToShDc(rgb);
    const float o = g.opacities.empty() ? 0.9f : std::clamp(g.opacities[i], 1e-4f, 1 - 1e-4f);
    out.opacity_logits[i] = io::Logit(o);
    const Eigen::Vector3f s = g.scales.empty() ? Eigen::Vector3f::Constant(0.01f) : g.scales[i];
    for (int a = 0; a < 3; ++a) out.log_scales[i](a) = std::log(std::max(s(a), 1e-4f));
    const Eigen::Quaternionf q =
        g.rotations.empty() ? Eigen::Quaternionf::Identity() : g.rotations[i].normalized();
    out.rotations[i] = Eigen::Vector4f(q.w(), q.x(), q.y(), q.z());
  }
  return out;
}

}  // namespace nsl::pipeline
