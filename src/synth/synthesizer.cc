#include "nslslam/synth/synthesizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <random>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/mesh_loader.h"
#include "nslslam/synth/pattern.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"

namespace fs = std::filesystem;

namespace nsl::synth {
namespace {

constexpr double kDeg = M_PI / 180.0;

uint8_t ToSrgb8(float linear) {
  const float c = std::clamp(linear, 0.0f, 1.0f);
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<uint8_t>(std::lround(255.0f * s));
}

// Diffuse shading: ambient + two ceiling lights with distance fall-off.
ImageRgb8 Shade(const GBuffer& g, const Scene& scene) {
  const Box3& r = scene.room;
  const Vec3f c = r.center().cast<float>();
  const float top = static_cast<float>(r.max().z()) - 0.3f;
  const Vec3f lights[2] = {Vec3f(c.x() - 0.25f * static_cast<float>(r.sizes().x()), c.y(), top),
                           Vec3f(c.x() + 0.25f * static_cast<float>(r.sizes().x()), c.y(), top)};
  ImageRgb8 out(g.depth.width(), g.depth.height());
  for (size_t i = 0; i < out.size(); ++i) {
    if (g.triangle.data()[i] < 0) continue;
    const Vec3f& p = g.point.data()[i];
    const Vec3f& n = g.normal.data()[i];
    float shade = 0.35f;
    for (const Vec3f& l : lights) {
      const Vec3f d = l - p;
      const float dist2 = d.squaredNorm();
      shade += 0.45f * std::max(0.0f, n.dot(d) / std::sqrt(dist2)) / (1.0f + 0.06f * dist2);
    }
    const Vec3f a = g.albedo.data()[i] * shade;
    out.data()[i] = Rgb8{ToSrgb8(a.x()), ToSrgb8(a.y()), ToSrgb8(a.z())};
  }
  return out;
}

TriangleMesh SceneToMesh(const Scene& scene) {
  TriangleMesh m;
  m.vertices = scene.vertices;
  m.faces = scene.triangles;
  m.colors.resize(scene.vertices.size());
  for (size_t t = 0; t < scene.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = scene.triangles[t][k];
      const Vec3f a = scene.Albedo(static_cast<int>(t), scene.vertices[v], k == 1, k == 2);
      m.colors[v] = {ToSrgb8(a.x()), ToSrgb8(a.y()), ToSrgb8(a.z())};
    }
  }
  return m;
}

PinholeCamera CameraFromFov(int w, int h, double hfov_deg) {
  const double f = 0.5 * w / std::tan(0.5 * hfov_deg * kDeg);
  return PinholeCamera(f, f, 0.5 * (w - 1), 0.5 * (h - 1), w, h);
}

// One IR view of the model: ambient from the view's own shading, reflectance by Retinex, pattern
// from the projector (lit where the shadow ray is free), calibrated beta.
struct IrView {
  ImageF32 ambient, reflectance;
  ProjectorSample sample;
};

IrView MakeIrView(const ImageRgb8& rgb, const DepthImage& depth, const PinholeCamera& cam,
                  const SE3& proj_from_cam, const PinholeCamera& proj, const ImageF32& pattern,
                  const LitFunction& lit, const SlModelOptions& sl, ThreadPool& pool) {
  IrView v;
  v.ambient = Luminance(rgb);
  if (sl.retinex) {
    v.reflectance = RetinexReflectance(v.ambient, sl.retinex_sigma);
  } else {
    v.reflectance = ImageF32(rgb.width(), rgb.height(), 1.0f);
  }
  v.sample = SampleProjector(depth, cam, proj_from_cam, proj, pattern, lit, &pool);
  return v;
}

LitFunction ShadowRays(const RayCaster& caster, const GBuffer& g, const Vec3f& proj_centre) {
  return [&caster, &g, proj_centre](int x, int y, const Eigen::Vector3d&) {
    return !caster.Occluded(proj_centre, g.point(x, y), 2e-3f);
  };
}

}  // namespace

void SynthOptions::Validate() const {
  Require(frames >= 1 && frames <= 1000000, "frames must be in [1, 1000000], got ", frames);
  Require(std::isfinite(fps) && fps > 0, "fps must be positive, got ", fps);
  Require(mode != SlMode::kNone, "mode must be projector or stereo, got '", ToName(mode), "'");
  Require(width >= 16 && height >= 16 && width <= 8192 && height <= 8192,
          "width x height must be between 16x16 and 8192x8192, got ", width, "x", height);
  Require(hfov_deg > 10 && hfov_deg < 170, "hfov_deg must be in (10, 170)");
  Require(projector_baseline > 0.001 && projector_baseline < 1,
          "projector_baseline must be in (0.001, 1) m");
  Require(stereo_baseline > 0.001 && stereo_baseline < 1,
          "stereo_baseline must be in (0.001, 1) m");
  Require(stereo_projector_fov_scale >= 1 && stereo_projector_fov_scale < 3,
          "stereo_projector_fov_scale must be in [1, 3)");
  const int sources = !mesh.empty() + !from_replica.empty() + !from_tum.empty();
  Require(sources <= 1, "synth: give at most one of --mesh, --from-replica, --from-tum");
  if (sources == 0) {
    const auto& names = PresetNames();
    if (std::find(names.begin(), names.end(), preset) == names.end()) {
      BuildPreset(preset, 0);  // throws the error that lists the known presets
    }
  }
  WithPrefix("sl", [&] { sl.Validate(); });
}

Rig MakeSynthRig(const SynthOptions& o, const PinholeCamera* rgb_override) {
  Rig rig;
  rig.fps = o.fps;
  rig.rgb = rgb_override ? *rgb_override : CameraFromFov(o.width, o.height, o.hfov_deg);
  rig.ir_left = rig.rgb;
  rig.rgb_from_ir_left = SE3();
  rig.right = rig.ir_left;
  if (o.mode == SlMode::kProjector) {
    rig.mode = SlMode::kProjector;
    rig.left_from_right = SE3::Trans(o.projector_baseline, 0, 0);
  } else {
    rig.mode = SlMode::kStereo;
    rig.left_from_right = SE3::Trans(o.stereo_baseline, 0, 0);
  }
  return rig;
}

namespace {

// Everything both synthesis paths share: the rig, the projector used for rendering (in projector
// mode the rig's virtual camera; in stereo mode a wider one half-way between the IR cameras) and
// the pattern it projects.
struct SlSetup {
  Rig rig;
  PinholeCamera projector;
  SE3 proj_from_left;
  ImageU8 pattern8;
  ImageF32 pattern;
};

SlSetup MakeSetup(const SynthOptions& o, const PinholeCamera* rgb_override) {
  SlSetup s;
  s.rig = MakeSynthRig(o, rgb_override);
  SE3 left_from_proj = s.rig.left_from_right;
  s.projector = s.rig.right;
  if (s.rig.mode == SlMode::kStereo) {
    s.projector = s.rig.ir_left;
    s.projector.fx /= o.stereo_projector_fov_scale;
    s.projector.fy /= o.stereo_projector_fov_scale;
    left_from_proj = SE3::Trans(0.5 * o.stereo_baseline, 0, 0);
  }
  s.proj_from_left = left_from_proj.Inverse();
  s.pattern8 = MakePattern(o.pattern, s.projector.width, s.projector.height,
                           static_cast<uint32_t>(o.seed) + 1u);
  s.pattern = ToFloat(s.pattern8);
  return s;
}

// The model's IR image of one view; beta is calibrated on the first call (the reference frame)
// and then kept.
ImageU8 ComposeView(const IrView& v, const SlModelOptions& sl, double* beta, std::mt19937& rng) {
  if (*beta <= 0) *beta = CalibrateBeta(v.ambient, v.reflectance, v.sample, sl);
  return ApplySensor(ComposeIr(v.ambient, v.reflectance, v.sample, *beta, sl), sl, rng);
}

SynthReport SynthesizeRendered(const SynthOptions& o, const std::string& out, ThreadPool& pool,
                               const std::function<void(int, int)>& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  Scene scene =
      o.mesh.empty() ? BuildPreset(o.preset, static_cast<uint32_t>(o.seed)) : LoadMeshScene(o.mesh);
  RayCaster caster(scene);
  TrajectoryOptions topt = o.trajectory;
  topt.frames = o.frames;
  topt.fps = o.fps;
  topt.seed =
      static_cast<uint32_t>(o.seed) * 31u +
      static_cast<uint32_t>(std::hash<std::string>{}(o.mesh.empty() ? o.preset : o.mesh) & 0xFFFFu);
  const GeneratedTrajectory traj = GenerateTrajectory(caster, topt);

  const SlSetup setup = MakeSetup(o, nullptr);
  const Rig& rig = setup.rig;
  const SE3 proj_from_right = setup.proj_from_left * rig.left_from_right;
  const Vec3 left_proj_centre = setup.proj_from_left.Inverse().Translation();

  io::SlSequenceWriter writer(out, rig);
  if (rig.mode == SlMode::kProjector) writer.WritePattern(setup.pattern8);
  io::WriteTriangleMesh((fs::path(out) / "scene.ply").string(), SceneToMesh(scene), true);

  SynthReport report;
  report.rig = rig;
  report.plane_segment_begin = traj.plane_segment_begin;
  report.plane_segment_end = traj.plane_segment_end;
  report.loop_frame = traj.loop_frame;
  double beta = o.sl.beta;
  std::mt19937 noise_rng(static_cast<uint32_t>(o.seed) * 7u + 3u);
  Trajectory gt;
  for (int f = 0; f < o.frames; ++f) {
    const SE3& world_from_left = traj.poses[f].world_from_cam;
    io::Frame frame;
    frame.index = f;
    frame.timestamp = f / o.fps;
    const GBuffer g = caster.Render(rig.ir_left, world_from_left, pool);
    frame.rgb = Shade(g, scene);
    frame.depth_gt = g.depth;
    const Vec3f proj_centre = (world_from_left * left_proj_centre).cast<float>();
    const IrView left =
        MakeIrView(frame.rgb, g.depth, rig.ir_left, setup.proj_from_left, setup.projector,
                   setup.pattern, ShadowRays(caster, g, proj_centre), o.sl, pool);
    frame.ir_left = ComposeView(left, o.sl, &beta, noise_rng);
    if (rig.mode == SlMode::kStereo) {
      const SE3 world_from_right = world_from_left * rig.left_from_right;
      const GBuffer gr = caster.Render(rig.right, world_from_right, pool);
      const ImageRgb8 rgb_r = Shade(gr, scene);
      const IrView right =
          MakeIrView(rgb_r, gr.depth, rig.right, proj_from_right, setup.projector, setup.pattern,
                     ShadowRays(caster, gr, proj_centre), o.sl, pool);
      frame.ir_right = ComposeView(right, o.sl, &beta, noise_rng);
    }
    writer.WriteFrame(frame);
    gt.push_back({frame.timestamp, world_from_left * rig.rgb_from_ir_left.Inverse()});
    if (progress) progress(f + 1, o.frames);
  }
  writer.Finish(gt);
  report.frames = o.frames;
  report.beta = beta;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

SynthReport SynthesizeConverted(const SynthOptions& o, const std::string& out, ThreadPool& pool,
                                const std::function<void(int, int)>& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  // Without a mesh there is no right view to render: converted sequences are projector mode.
  Require(o.mode == SlMode::kProjector, "synth: --from-replica/--from-tum need --mode projector");
  const bool replica = !o.from_replica.empty();
  const io::Sequence src = replica ? io::OpenReplica(o.from_replica) : io::OpenTumRgbd(o.from_tum);
  Require(replica || src.has(io::kSensorDepth), src.root, ": needs depth images");
  SynthOptions opts = o;
  opts.fps = src.rig.fps;
  const SlSetup setup = MakeSetup(opts, &src.rig.rgb);
  const Rig& rig = setup.rig;

  io::SlSequenceWriter writer(out, rig);
  writer.WritePattern(setup.pattern8);
  if (!src.scene_mesh.empty()) {
    std::error_code ec;
    fs::remove(fs::path(out) / "scene.ply", ec);
    fs::create_symlink(src.scene_mesh, fs::path(out) / "scene.ply", ec);
    if (ec) log::Warn("cannot link ", src.scene_mesh, " as scene.ply: ", ec.message());
  }
  SynthReport report;
  report.rig = rig;
  double beta = o.sl.beta;
  std::mt19937 noise_rng(static_cast<uint32_t>(o.seed) * 7u + 3u);
  Trajectory gt;
  const int n = std::min(src.size(), o.frames);
  int written = 0;
  for (int i = 0; i < n; ++i) {
    const auto pose = src.GroundTruthPose(i);
    if (!pose) {
      ++report.skipped_frames;
      continue;
    }
    const io::Frame in = src.Load(i, io::kRgb | io::kDepthGt | io::kSensorDepth);
    io::Frame frame;
    frame.index = written;
    // The source's own timestamp (TUM's rgb.txt time, Replica's i / replica_fps), so that the
    // written sequence still lines up with the source's ground truth and tools (evo, TUM's
    // evaluate_ate.py); frames without a pose are skipped, so the index alone would not do.
    frame.timestamp = in.timestamp;
    frame.rgb = in.rgb;
    frame.depth_gt = replica ? in.depth_gt : in.sensor_depth;
    const IrView left = MakeIrView(
        frame.rgb, frame.depth_gt, rig.ir_left, setup.proj_from_left, setup.projector,
        setup.pattern,
        DepthMapVisibility(frame.depth_gt, rig.ir_left, setup.proj_from_left, setup.projector),
        o.sl, pool);
    frame.ir_left = ComposeView(left, o.sl, &beta, noise_rng);
    writer.WriteFrame(frame);
    gt.push_back({frame.timestamp, *pose});
    ++written;
    if (progress) progress(i + 1, n);
  }
  Require(written > 0, src.root, ": no frame has a ground-truth pose");
  writer.Finish(gt);
  report.frames = written;
  report.beta = beta;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace

SynthReport Synthesize(const SynthOptions& o, const std::string& out, ThreadPool& pool,
                       const std::function<void(int, int)>& progress) {
  o.Validate();
  if (!o.from_replica.empty() || !o.from_tum.empty())
    return SynthesizeConverted(o, out, pool, progress);
  return SynthesizeRendered(o, out, pool, progress);
}

}  // namespace nsl::synth
