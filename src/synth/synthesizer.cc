#include "nslslam/synth/synthesizer.h"

#include <algorithm>
#include <atomic>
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
#include "nslslam/synth/point_rows.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "nslslam/synth/srgb.h"

namespace fs = std::filesystem;

namespace nsl::synth {
namespace {

constexpr double kDeg = M_PI / 180.0;

// A glossy material's lobe: the specular share `ks` of its reflection goes into a normalised
// Blinn-Phong lobe around the mirror direction ((e + 8) / 8 times a diffuse reflection's value at
// its peak), the rest is diffuse. ks 0: a matte material.
struct Gloss {
  float ks = 0.0f, exponent = 1.0f;
  // The reflection towards `to_eye` of light arriving from `to_light` (unit vectors) relative to
  // a matte surface's.
  float Factor(const Vec3f& n, const Vec3f& to_light, const Vec3f& to_eye) const {
    if (ks <= 0.0f) return 1.0f;
    const Vec3f h = (to_light + to_eye).normalized();
    const float c = std::max(0.0f, n.dot(h));
    return (1.0f - ks) + ks * (exponent + 8.0f) / 8.0f * std::pow(c, exponent);
  }
};

// Shading: ambient + two ceiling lights with distance fall-off (linear RGB; 0 where nothing is
// hit), glossy where the material is (per material; empty: all matte). Needs the render's
// triangle, point, normal and albedo, and for glossy materials the eye (camera centre) of each
// row.
class Shader {
 public:
  Shader(const Scene& scene, std::vector<Gloss> material_gloss)
      : scene_(scene), gloss_(std::move(material_gloss)) {
    const Box3& r = scene.room;
    const Vec3f c = r.center().cast<float>();
    const float top = static_cast<float>(r.max().z()) - 0.3f;
    lights_[0] = Vec3f(c.x() - 0.25f * static_cast<float>(r.sizes().x()), c.y(), top);
    lights_[1] = Vec3f(c.x() + 0.25f * static_cast<float>(r.sizes().x()), c.y(), top);
  }
  const Gloss* GlossOf(int32_t tri) const {
    if (gloss_.empty() || tri < 0) return nullptr;
    const int32_t m = scene_.triangle_material[tri];
    return m < 0 || gloss_[m].ks <= 0.0f ? nullptr : &gloss_[m];
  }
  // Rows [y0, y1) of `out`, which has the render's size; eyes[y]: row y's camera centre.
  void Rows(const GBuffer& g, int y0, int y1, const std::vector<Vec3f>& eyes,
            Image<Vec3f>* out) const {
    const size_t W = static_cast<size_t>(g.triangle.width());
    for (int y = y0; y < y1; ++y) {
      for (size_t i = static_cast<size_t>(y) * W; i < static_cast<size_t>(y + 1) * W; ++i) {
        const int32_t tri = g.triangle.data()[i];
        if (tri < 0) {
          out->data()[i] = Vec3f::Zero();
          continue;
        }
        const Vec3f& p = g.point.data()[i];
        const Vec3f& n = g.normal.data()[i];
        const Gloss* gloss = GlossOf(tri);
        float shade = 0.35f, highlight = 0.0f;
        Vec3f to_eye = Vec3f::Zero();
        if (gloss) {
          shade *= 1.0f - gloss->ks;
          to_eye = (eyes[y] - p).normalized();
        }
        for (const Vec3f& l : lights_) {
          const Vec3f d = l - p;
          const float dist2 = d.squaredNorm();
          const float light =
              0.45f * std::max(0.0f, n.dot(d) / std::sqrt(dist2)) / (1.0f + 0.06f * dist2);
          if (!gloss) {
            shade += light;
            continue;
          }
          // The lobe minus its diffuse part: the diffuse share scales the albedo, the specular
          // highlight is white (a dielectric's).
          const float f = gloss->Factor(n, d / std::sqrt(dist2), to_eye);
          shade += light * (1.0f - gloss->ks);
          highlight += light * (f - (1.0f - gloss->ks));
        }
        out->data()[i] = g.albedo.data()[i] * shade;
        if (gloss) out->data()[i] += Vec3f::Constant(highlight);
      }
    }
  }

 private:
  const Scene& scene_;
  std::vector<Gloss> gloss_;
  Vec3f lights_[2];
};

// PinholeCamera::Backproject with its per-column and per-row factors from tables (the same
// values: (u - cx) / fx * z).
struct Backprojector {
  std::vector<double> col, row;
  explicit Backprojector(const PinholeCamera& c) : col(c.width), row(c.height) {
    for (int x = 0; x < c.width; ++x) col[x] = (x - c.cx) / c.fx;
    for (int y = 0; y < c.height; ++y) row[y] = (y - c.cy) / c.fy;
  }
  Vec3 At(int x, int y, float z) const {
    const double zd = z;
    return Vec3(col[x] * zd, row[y] * zd, zd);
  }
};

// A bilinear sample at (u, v), clamped to a width x height image (a warp's fallback at the
// border); one position for several images of that size.
struct ClampedBilinear {
  int x0, y0, x1, y1;
  float fx, fy;
  ClampedBilinear(int width, int height, double u, double v) {
    const double uc = std::clamp(u, 0.0, width - 1.0), vc = std::clamp(v, 0.0, height - 1.0);
    x0 = std::min(static_cast<int>(uc), std::max(0, width - 2));
    y0 = std::min(static_cast<int>(vc), std::max(0, height - 2));
    x1 = std::min(x0 + 1, width - 1);
    y1 = std::min(y0 + 1, height - 1);
    fx = static_cast<float>(uc - x0);
    fy = static_cast<float>(vc - y0);
  }
  template <typename Img>
  typename Img::Pixel operator()(const Img& img) const {
    const typename Img::Pixel a = img(x0, y0) + fx * (img(x1, y0) - img(x0, y0));
    const typename Img::Pixel b = img(x0, y1) + fx * (img(x1, y1) - img(x0, y1));
    return a + fy * (b - a);
  }
};

TriangleMesh SceneToMesh(const Scene& scene) {
  TriangleMesh m;
  m.vertices = scene.vertices;
  m.faces = scene.triangles;
  m.colors.resize(scene.vertices.size());
  for (size_t t = 0; t < scene.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = scene.triangles[t][k];
      const Vec3f a = scene.Albedo(static_cast<int>(t), scene.vertices[v], k == 1, k == 2);
      m.colors[v] = {LinearToSrgb8(a.x()), LinearToSrgb8(a.y()), LinearToSrgb8(a.z())};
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

}  // namespace

void HandheldOptions::Validate() const {
  auto in = [](double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; };
  Require(in(max_speed, 0.05, 5), "max_speed must be in [0.05, 5] m/s, got ", max_speed);
  Require(nominal_speed > 0 && nominal_speed <= max_speed,
          "nominal_speed must be in (0, max_speed], got ", nominal_speed);
  Require(in(max_angular_speed_deg, 10, 720), "max_angular_speed_deg must be in [10, 720], got ",
          max_angular_speed_deg);
  Require(in(jitter_position, 0, 0.05), "jitter_position must be in [0, 0.05] m, got ",
          jitter_position);
  Require(in(jitter_rotation_deg, 0, 5), "jitter_rotation_deg must be in [0, 5], got ",
          jitter_rotation_deg);
  Require(in(jitter_max_hz, 0.4, 30), "jitter_max_hz must be in [0.4, 30], got ", jitter_max_hz);
  Require(in(fast_turn_rate_hz, 0, 5), "fast_turn_rate_hz must be in [0, 5], got ",
          fast_turn_rate_hz);
  Require(std::isfinite(fast_turn_peak_deg_s) && fast_turn_peak_deg_s > 0 &&
              fast_turn_peak_deg_s < max_angular_speed_deg,
          "fast_turn_peak_deg_s must be in (0, max_angular_speed_deg), got ", fast_turn_peak_deg_s);
  Require(in(fast_turn_deg, 1, 120), "fast_turn_deg must be in [1, 120], got ", fast_turn_deg);
  Require(in(dot_spacing_px, 2, 50), "dot_spacing_px must be in [2, 50], got ", dot_spacing_px);
  Require(in(dot_sigma_px, 0.2, 10), "dot_sigma_px must be in [0.2, 10], got ", dot_sigma_px);
  // Odd: one sub-frame sits at the frame's time (its render is the ground truth and the others'
  // texture source). Each one is a ray cast: more than 7 takes synthesis far below 5 frames/s.
  Require(subframes >= 1 && subframes <= 7 && subframes % 2 == 1,
          "subframes must be odd and in [1, 7], got ", subframes);
  Require(in(exposure_ms, 0, 100), "exposure_ms must be in [0, 100], got ", exposure_ms);
  Require(in(rgb_time_offset_ms, -100, 100), "rgb_time_offset_ms must be in [-100, 100], got ",
          rgb_time_offset_ms);
  Require(in(gain, 0.05, 4), "gain must be in [0.05, 4], got ", gain);
  Require(in(gain_drift, 0, 0.9), "gain_drift must be in [0, 0.9], got ", gain_drift);
  Require(in(gain_step, 0, 0.9), "gain_step must be in [0, 0.9], got ", gain_step);
  Require(in(gain_steps_hz, 0, 10), "gain_steps_hz must be in [0, 10], got ", gain_steps_hz);
  Require(in(read_noise, 0, 0.5), "read_noise must be in [0, 0.5], got ", read_noise);
  Require(in(alpha, 0, 4), "alpha must be in [0, 4], got ", alpha);
  Require(in(calibration_error, 0, 0.1), "calibration_error must be in [0, 0.1], got ",
          calibration_error);
  Require(in(dark_fraction, 0, 1), "dark_fraction must be in [0, 1], got ", dark_fraction);
  Require(in(dark_reflectance, 0, 1), "dark_reflectance must be in [0, 1], got ", dark_reflectance);
  Require(in(rgb_rolling_shutter_ms, 0, 100), "rgb_rolling_shutter_ms must be in [0, 100], got ",
          rgb_rolling_shutter_ms);
  Require(in(ir_rolling_shutter_ms, 0, 100), "ir_rolling_shutter_ms must be in [0, 100], got ",
          ir_rolling_shutter_ms);
  Require(in(glossy_fraction, 0, 1), "glossy_fraction must be in [0, 1], got ", glossy_fraction);
  Require(in(glossy_specular, 0, 1), "glossy_specular must be in [0, 1], got ", glossy_specular);
  Require(in(glossy_exponent, 1, 1000), "glossy_exponent must be in [1, 1000], got ",
          glossy_exponent);
}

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
  Require(realism == Realism::kEasy || (from_replica.empty() && from_tum.empty()),
          "synth.realism handheld needs a rendered scene (a preset or --mesh): converted "
          "sequences keep their own motion and camera");
  WithPrefix("sl", [&] { sl.Validate(); });
  WithPrefix("handheld", [&] { handheld.Validate(); });
}

TrajectoryOptions HandheldTrajectory(const HandheldOptions& h, TrajectoryOptions t) {
  t.nominal_speed = h.nominal_speed;
  t.max_speed = h.max_speed;
  t.max_angular_speed_deg = h.max_angular_speed_deg;
  t.jitter_position = h.jitter_position;
  t.jitter_rotation_deg = h.jitter_rotation_deg;
  t.jitter_max_hz = h.jitter_max_hz;
  t.fast_turn_rate_hz = h.fast_turn_rate_hz;
  t.fast_turn_peak_deg_s = h.fast_turn_peak_deg_s;
  t.fast_turn_deg = h.fast_turn_deg;
  return t;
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
  const uint32_t pattern_seed = static_cast<uint32_t>(o.seed) + 1u;
  if (o.realism == Realism::kHandheld && o.pattern == "d435") {
    // The real projector's density and dot size, given at 848 px and scaled to this width.
    const double scale = s.projector.width / 848.0;
    s.pattern8 = GenerateDotPatternWithSpacing(s.projector.width, s.projector.height, pattern_seed,
                                               std::max(2.0, o.handheld.dot_spacing_px * scale),
                                               std::max(0.2, o.handheld.dot_sigma_px * scale));
  } else {
    s.pattern8 = MakePattern(o.pattern, s.projector.width, s.projector.height, pattern_seed);
  }
  s.pattern = ToFloat(s.pattern8);
  return s;
}

// The model's IR image of one view; beta is calibrated on the first call (the reference frame)
// and then kept.
ImageU8 ComposeView(const IrView& v, const SlModelOptions& sl, double* beta, std::mt19937& rng) {
  if (*beta <= 0) *beta = CalibrateBeta(v.ambient, v.reflectance, v.sample, sl);
  return ApplySensor(ComposeIr(v.ambient, v.reflectance, v.sample, *beta, sl), sl, rng);
}

// Auto-exposure of one camera: gain(t) = mean * (1 + drift * slow(t)) * level(t), slow(t) two
// sines with periods of 5-20 s, level(t) piecewise constant, redrawn at Poisson steps.
class AutoExposure {
 public:
  AutoExposure() = default;  // gain 1
  AutoExposure(const HandheldOptions& h, double duration, uint32_t seed)
      : mean_(h.gain), drift_(h.gain_drift) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u01(0, 1);
    for (int k = 0; k < 2; ++k) {
      freq_[k] = 1.0 / (5.0 + 15.0 * u01(rng));
      phase_[k] = 2 * M_PI * u01(rng);
    }
    if (h.gain_steps_hz > 0 && h.gain_step > 0) {
      std::exponential_distribution<double> gap(h.gain_steps_hz);
      for (double t = gap(rng); t < duration + 1.0; t += gap(rng))
        steps_.push_back({t, 1.0 + h.gain_step * (2 * u01(rng) - 1)});
    }
  }
  float operator()(double t) const {
    double level = 1.0;
    for (const auto& [at, value] : steps_)
      if (at <= t) level = value;
    const double slow = 0.5 * (std::sin(2 * M_PI * freq_[0] * t + phase_[0]) +
                               std::sin(2 * M_PI * freq_[1] * t + phase_[1]));
    return static_cast<float>(mean_ * (1.0 + drift_ * slow) * level);
  }

 private:
  double mean_ = 1.0, drift_ = 0.0;
  double freq_[2] = {}, phase_[2] = {};
  std::vector<std::pair<double, double>> steps_;
};

// The calibration a user of the sequence would have: every camera's focal lengths and the
// baseline off by `error` (relative, signs from the seed); the principal points are kept.
Rig MiscalibratedRig(const Rig& rig, double error, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> coin(0, 1);
  const double focal = 1.0 + (coin(rng) ? error : -error);
  const double base = 1.0 + (coin(rng) ? error : -error);
  Rig out = rig;
  for (PinholeCamera* c : {&out.ir_left, &out.right, &out.rgb}) {
    c->fx *= focal;
    c->fy *= focal;
  }
  out.left_from_right =
      SE3(rig.left_from_right.Rotation(), rig.left_from_right.Translation() * base);
  return out;
}

// Per material, the factor its IR reflectance (projector and ambient) is scaled by.
std::vector<float> MaterialIrReflectance(const Scene& scene, const HandheldOptions& h,
                                         uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<float> out(scene.materials.size(), 1.0f);
  for (float& f : out)
    if (u01(rng) < h.dark_fraction) f = static_cast<float>(h.dark_reflectance);
  return out;
}

std::vector<Gloss> MaterialGloss(const Scene& scene, const HandheldOptions& h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<Gloss> out(scene.materials.size());
  for (Gloss& g : out) {
    if (u01(rng) >= h.glossy_fraction) continue;
    g.ks = static_cast<float>(h.glossy_specular);
    g.exponent = static_cast<float>(h.glossy_exponent);
  }
  return out;
}

// The time of row y of an image of `height` rows read out over `readout` seconds, relative to
// the frame's time (the middle of the readout).
double RowTime(int y, int height, double readout) {
  return readout == 0.0 ? 0.0 : readout * RollingShutterRowShare(y, height);
}

SynthReport SynthesizeRendered(const SynthOptions& o, const std::string& out, ThreadPool& pool,
                               const std::function<void(int, int)>& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  const bool handheld = o.realism == Realism::kHandheld;
  const HandheldOptions& hh = o.handheld;
  Scene scene =
      o.mesh.empty() ? BuildPreset(o.preset, static_cast<uint32_t>(o.seed)) : LoadMeshScene(o.mesh);
  RayCaster caster(scene);
  TrajectoryOptions topt = o.trajectory;
  topt.frames = o.frames;
  topt.fps = o.fps;
  topt.seed =
      static_cast<uint32_t>(o.seed) * 31u +
      static_cast<uint32_t>(std::hash<std::string>{}(o.mesh.empty() ? o.preset : o.mesh) & 0xFFFFu);
  SlModelOptions sl = o.sl;
  if (handheld) {
    topt = HandheldTrajectory(hh, topt);
    sl.read_noise = hh.read_noise;
    sl.alpha = hh.alpha;
  }
  const GeneratedTrajectory traj = GenerateTrajectory(caster, topt);

  const SlSetup setup = MakeSetup(o, nullptr);
  const Rig& rig = setup.rig;  // rendered with
  const uint32_t seed = static_cast<uint32_t>(o.seed);
  Rig written = handheld ? MiscalibratedRig(rig, hh.calibration_error, seed * 53u + 11u) : rig;
  // The colour camera's readout is part of what a user's calibration says (a datasheet value).
  if (handheld) written.rgb_readout_ms = hh.rgb_rolling_shutter_ms;
  const SE3 proj_from_right = setup.proj_from_left * rig.left_from_right;
  const Vec3 left_proj_centre = setup.proj_from_left.Inverse().Translation();

  // The tier's timing: sub-frame offsets within the exposure (box filter: evenly spaced mid-
  // points), the colour camera's clock offset, and both cameras' auto-exposure.
  const int subframes = handheld ? hh.subframes : 1;
  std::vector<double> sub_dt(subframes, 0.0);
  for (int k = 0; k < subframes; ++k)
    sub_dt[k] = (handheld ? 1e-3 * hh.exposure_ms : 0.0) * ((k + 0.5) / subframes - 0.5);
  const double rgb_offset = handheld ? 1e-3 * hh.rgb_time_offset_ms : 0.0;
  const double duration = o.frames / o.fps;
  const AutoExposure ir_gain =
      handheld ? AutoExposure(hh, duration, seed * 61u + 1u) : AutoExposure();
  const AutoExposure rgb_gain =
      handheld ? AutoExposure(hh, duration, seed * 61u + 2u) : AutoExposure();
  const std::vector<float> material_ir =
      handheld ? MaterialIrReflectance(scene, hh, seed * 67u + 5u) : std::vector<float>();
  const double ir_readout = handheld ? 1e-3 * hh.ir_rolling_shutter_ms : 0.0;
  const double rgb_readout = handheld ? 1e-3 * hh.rgb_rolling_shutter_ms : 0.0;

  io::SlSequenceWriter writer(out, written);
  if (rig.mode == SlMode::kProjector) writer.WritePattern(setup.pattern8);
  io::WriteTriangleMesh((fs::path(out) / "scene.ply").string(), SceneToMesh(scene), true);

  SynthReport report;
  report.rig = written;
  report.rendered_rig = rig;
  report.plane_segment_begin = traj.plane_segment_begin;
  report.plane_segment_end = traj.plane_segment_end;
  report.loop_frame = traj.loop_frame;
  report.fast_turns = traj.fast_turns;
  double beta = sl.beta;
  std::mt19937 noise_rng(static_cast<uint32_t>(o.seed) * 7u + 3u);
  const Srgb8Encoder srgb8;
  const Shader shader(scene,
                      handheld ? MaterialGloss(scene, hh, seed * 71u + 9u) : std::vector<Gloss>());
  // Per row of an image: the camera's pose at the row's time (rolling shutter) and its centre.
  struct RowPoses {
    std::vector<SE3> world_from_left, world_from_cam;
    std::vector<Vec3f> eyes;
  };
  auto row_poses = [&](double t, int height, double readout, const SE3& left_from_cam,
                       RowPoses* r) {
    for (auto* v : {&r->world_from_left, &r->world_from_cam}) v->resize(height);
    r->eyes.resize(static_cast<size_t>(height));
    for (int y = 0; y < height; ++y) {
      if (readout == 0.0 && y > 0) {
        r->world_from_left[y] = r->world_from_left[0];
        r->world_from_cam[y] = r->world_from_cam[0];
      } else {
        r->world_from_left[y] = traj.pose_at(t + RowTime(y, height, readout));
        r->world_from_cam[y] = r->world_from_left[y] * left_from_cam;
      }
      r->eyes[y] = r->world_from_cam[y].Translation().cast<float>();
    }
  };

  // A row's camera-frame points and their images under one transform at a time, as arrays
  // (point_rows.h: the point-by-point values, two at a time), plus the row's shadow rays.
  struct RowScratch {
    std::vector<double> x, y, z;           // Backproject of each pixel (z 0: no depth)
    std::vector<double> tx, ty, tz, u, v;  // the points transformed, and projected
    std::vector<int> lit_x;                // shadow-ray candidates: pixel, point, p, zp
    std::vector<Vec3f> lit_point;
    std::vector<float> lit_p, lit_zp;
    std::vector<uint8_t> occluded;
    void Resize(size_t w) {
      if (x.size() >= w) return;
      for (auto* a : {&x, &y, &z, &tx, &ty, &tz, &u, &v}) a->resize(w);
      lit_x.resize(w);
      lit_point.resize(w);
      lit_p.resize(w);
      lit_zp.resize(w);
      occluded.resize(w);
    }
  };
  auto backproject_row = [](int y, const DepthImage& depth, const Backprojector& bp,
                            RowScratch* s) {
    const size_t W = static_cast<size_t>(depth.width());
    s->Resize(W);
    const float* d = depth.row(y);
    const double ry = bp.row[y];
    for (size_t x = 0; x < W; ++x) {
      const double z = d[x];
      s->x[x] = bp.col[x] * z;
      s->y[x] = ry * z;
      s->z[x] = z;
    }
  };
  auto transform_row = [](const SE3& T, const PinholeCamera& c, size_t W, RowScratch* s) {
    TransformPoints(T, W, s->x.data(), s->y.data(), s->z.data(), s->tx.data(), s->ty.data(),
                    s->tz.data());
    ProjectPoints(c, W, s->tx.data(), s->ty.data(), s->tz.data(), s->u.data(), s->v.data());
  };
  // The pattern term of one row of a view (SampleProjector with ray-traced projector shadows:
  // a shadow ray from the projector centre to the rendered point, 2 mm short at both ends), from
  // the row's points in `s` (backproject_row). A shadow ray is cast only where the pattern
  // sample is non-zero: where it is zero the model's pattern term is zero lit or not
  // (IrModelValue), so zp is left 0 there.
  auto lit_pattern_row = [&](int y, const GBuffer& g, const SE3& proj_from_cam,
                             const Vec3f& proj_centre, RowScratch* s, float* pattern_row,
                             float* zp_row) {
    const PinholeCamera& proj = setup.projector;
    const int W = g.depth.width();
    transform_row(proj_from_cam, proj, static_cast<size_t>(W), s);
    int n = 0;
    const float* depth = g.depth.row(y);
    for (int x = 0; x < W; ++x) {
      pattern_row[x] = 0.0f;
      zp_row[x] = 0.0f;
      if (!(depth[x] > 0)) continue;
      if (s->tz[x] <= 1e-6) continue;
      const double u = s->u[x], v = s->v[x];
      if (u < 0 || v < 0 || u > proj.width - 1 || v > proj.height - 1) continue;
      const float p = SampleBilinearInside(setup.pattern, u, v);
      if (!(p > 0)) continue;
      s->lit_x[n] = x;
      s->lit_point[n] = g.point(x, y);
      s->lit_p[n] = p;
      s->lit_zp[n] = static_cast<float>(s->tz[x]);
      ++n;
    }
    caster.OccludedFrom(proj_centre, s->lit_point.data(), n, 2e-3f, s->occluded.data());
    for (int i = 0; i < n; ++i) {
      if (s->occluded[i]) continue;
      pattern_row[s->lit_x[i]] = s->lit_p[i];
      zp_row[s->lit_x[i]] = s->lit_zp[i];
    }
  };
  auto rows = [&](int height, const std::function<void(int, int)>& fn) {
    pool.ParallelFor(
        static_cast<size_t>(height),
        [&](size_t y0, size_t y1) { fn(static_cast<int>(y0), static_cast<int>(y1)); }, 4);
  };
  // Serial jobs that need not wait for the rows (writing the previous frame's files, drawing
  // this frame's sensor noise: each in order from frame to frame, since every frame's pattern
  // pass runs them all). The next pattern pass runs them on whichever of the pool's threads is
  // free, beside its rows: items are the jobs, then blocks of 4 rows, taken in that order from a
  // shared counter. What a job or a row computes does not depend on the thread.
  std::vector<std::function<void()>> side_jobs;
  auto rows_with_side_jobs = [&](int height, const std::function<void(int, int)>& fn) {
    std::vector<std::function<void()>> jobs;
    jobs.swap(side_jobs);
    constexpr int kBlock = 4;
    const size_t blocks = static_cast<size_t>((height + kBlock - 1) / kBlock);
    const size_t items = jobs.size() + blocks;
    std::atomic<size_t> next{0};
    pool.ParallelFor(
        static_cast<size_t>(pool.size()),
        [&](size_t, size_t) {
          for (size_t i = next++; i < items; i = next++) {
            if (i < jobs.size()) {
              jobs[i]();
            } else {
              const int y0 = static_cast<int>(i - jobs.size()) * kBlock;
              fn(y0, std::min(height, y0 + kBlock));
            }
          }
        },
        1);
  };
  // One camera's exposure: the sub-frames' noise-free IR summed into `sum`. The centre sub-frame
  // (at the frame's time) is a full render; the others are geometry-only renders whose ambient
  // and reflectance are the centre's warped, with the pattern sampled at their own geometry.
  // beta is calibrated on the first view. The images are kept from frame to frame (no
  // allocation per frame).
  struct Exposure {
    RowPoses centre_rows, sub_rows;
    GBuffer centre, sub;
    Image<Vec3f> centre_linear;
    ImageF32 ambient, reflectance;
    ProjectorSample sample;  // the centre's pattern and zp
    ImageF32 sum;
  };
  auto expose_camera = [&](double t, double readout, const PinholeCamera& cam,
                           const SE3& left_from_cam, const SE3& proj_from_cam, float finish,
                           Exposure* e) {
    const int W = cam.width, H = cam.height;
    const Backprojector bp(cam);
    row_poses(t, H, readout, left_from_cam, &e->centre_rows);
    const std::vector<SE3>& centre_pose = e->centre_rows.world_from_cam;
    caster.RenderRowsInto(cam, centre_pose, pool, RayCaster::kAllParts, &e->centre);
    // The shaded colour, and the ambient: the luminance of its 8-bit sRGB view.
    if (!e->centre_linear.SameSize(W, H)) e->centre_linear.Reset(W, H, Vec3f::Zero());
    if (!e->ambient.SameSize(W, H)) e->ambient.Reset(W, H);
    rows(H, [&](int y0, int y1) {
      shader.Rows(e->centre, y0, y1, e->centre_rows.eyes, &e->centre_linear);
      for (size_t i = static_cast<size_t>(y0) * W; i < static_cast<size_t>(y1) * W; ++i) {
        const Vec3f& a = e->centre_linear.data()[i];
        const Rgb8 p{srgb8(a.x()), srgb8(a.y()), srgb8(a.z())};
        e->ambient.data()[i] = (0.299f * p.r + 0.587f * p.g + 0.114f * p.b) / 255.0f;
      }
    });
    if (sl.retinex) {
      e->reflectance = RetinexReflectance(e->ambient, sl.retinex_sigma, &pool);
    } else if (!e->reflectance.SameSize(W, H)) {
      e->reflectance.Reset(W, H, 1.0f);
    }
    const SE3 cam_from_left = left_from_cam.Inverse();
    std::vector<Vec3f> centre_proj(static_cast<size_t>(H));
    for (int y = 0; y < H; ++y)
      centre_proj[y] = (centre_pose[y] * cam_from_left * left_proj_centre).cast<float>();
    if (!e->sample.pattern.SameSize(W, H)) {
      e->sample.pattern.Reset(W, H);
      e->sample.zp.Reset(W, H);
    }
    if (!e->sum.SameSize(W, H)) e->sum.Reset(W, H);
    // The last pass that adds to the sum also scales it by `finish` (mean times gain).
    auto compose_centre = [&](int y0, int y1) {
      for (size_t i = static_cast<size_t>(y0) * W; i < static_cast<size_t>(y1) * W; ++i) {
        const float v =
            std::clamp(IrModelValue(e->ambient.data()[i], e->reflectance.data()[i],
                                    e->sample.pattern.data()[i], e->sample.zp.data()[i], beta, sl),
                       0.0f, 1.0f);
        e->sum.data()[i] = subframes == 1 ? v * finish : v;
      }
    };
    const bool calibrate = beta <= 0;
    rows_with_side_jobs(H, [&](int y0, int y1) {
      RowScratch scratch;
      for (int y = y0; y < y1; ++y) {
        if (!material_ir.empty()) {
          for (size_t i = static_cast<size_t>(y) * W; i < static_cast<size_t>(y + 1) * W; ++i) {
            const int32_t tri = e->centre.triangle.data()[i];
            const int32_t m = tri < 0 ? -1 : scene.triangle_material[tri];
            if (m < 0) continue;
            e->ambient.data()[i] *= material_ir[m];
            e->reflectance.data()[i] *= material_ir[m];
            // A glossy surface sends the projector's light into its lobe: the dots facing the
            // camera (the projector sits beside it) flare, the others fade.
            if (const Gloss* gloss = shader.GlossOf(tri)) {
              const Vec3f& p = e->centre.point.data()[i];
              e->reflectance.data()[i] *=
                  gloss->Factor(e->centre.normal.data()[i], (centre_proj[y] - p).normalized(),
                                (e->centre_rows.eyes[y] - p).normalized());
            }
          }
        }
        backproject_row(y, e->centre.depth, bp, &scratch);
        lit_pattern_row(y, e->centre, proj_from_cam, centre_proj[y], &scratch,
                        e->sample.pattern.row(y), e->sample.zp.row(y));
        if (!calibrate) compose_centre(y, y + 1);
      }
    });
    if (calibrate) {
      beta = CalibrateBeta(e->ambient, e->reflectance, e->sample, sl);
      rows(H, compose_centre);
    }
    for (int k = 0; k < subframes; ++k) {
      if (k == subframes / 2) continue;  // the centre (sub_dt 0)
      row_poses(t + sub_dt[k], H, readout, left_from_cam, &e->sub_rows);
      const std::vector<SE3>& pose = e->sub_rows.world_from_cam;
      caster.RenderRowsInto(cam, pose, pool, RayCaster::kDepth | RayCaster::kPoint, &e->sub);
      // The sub-frame's pixel with depth shows the centre's ambient and reflectance at
      // cam.Project(centre_from_sub * x_c), sampled bilinearly and clamped to the image; a pixel
      // without depth, or whose point is behind the centre camera, keeps the centre's own value.
      // The projector moves with the camera, so the dots are not warped but sampled anew.
      std::vector<SE3> centre_from_sub(static_cast<size_t>(H));
      std::vector<Vec3f> proj_centre(static_cast<size_t>(H));
      for (int y = 0; y < H; ++y) {
        centre_from_sub[y] = centre_pose[y].Inverse() * pose[y];
        proj_centre[y] = (e->sub_rows.world_from_left[y] * left_proj_centre).cast<float>();
      }
      const bool last = k == subframes - 1;
      rows(H, [&](int y0, int y1) {
        RowScratch scratch;
        std::vector<float> pattern(W), zp(W);
        for (int y = y0; y < y1; ++y) {
          backproject_row(y, e->sub.depth, bp, &scratch);
          lit_pattern_row(y, e->sub, proj_from_cam, proj_centre[y], &scratch, pattern.data(),
                          zp.data());
          transform_row(centre_from_sub[y], cam, static_cast<size_t>(W), &scratch);
          const float* depth = e->sub.depth.row(y);
          const float* own_ambient = e->ambient.row(y);
          const float* own_reflectance = e->reflectance.row(y);
          float* sum = e->sum.row(y);
          for (int x = 0; x < W; ++x) {
            float ambient = own_ambient[x], reflectance = own_reflectance[x];
            if (depth[x] > 0 && scratch.tz[x] > 1e-6) {
              const ClampedBilinear at(W, H, scratch.u[x], scratch.v[x]);
              ambient = at(e->ambient);
              reflectance = at(e->reflectance);
            }
            const float v = std::clamp(
                IrModelValue(ambient, reflectance, pattern[x], zp[x], beta, sl), 0.0f, 1.0f);
            sum[x] = last ? (sum[x] + v) * finish : sum[x] + v;
          }
        }
      });
    }
  };

  Exposure left, right;
  const Backprojector rgb_bp(rig.rgb);
  GBuffer rgb_g;
  RowPoses rgb_rows;
  Image<Vec3f> rgb_lin;
  SensorNoise noise_left, noise_right;
  io::Frame previous;  // the last frame, while its files are written
  Trajectory gt;
  for (int f = 0; f < o.frames; ++f) {
    const double t = f / o.fps;  // mid-exposure: the ground truth's time
    const SE3& world_from_left = traj.poses[f].world_from_cam;
    io::Frame frame;
    frame.index = f;
    frame.timestamp = t;
    // The sensor noise's draws, left image first, as ApplySensor would take them.
    side_jobs.push_back([&] {
      DrawSensorNoise(rig.ir_left.width, rig.ir_left.height, sl, noise_rng, &noise_left);
      if (rig.mode == SlMode::kStereo)
        DrawSensorNoise(rig.right.width, rig.right.height, sl, noise_rng, &noise_right);
    });
    // The IR exposures' mean times the gain, applied by the last pass over each sum.
    const float ir_w = ir_gain(t) / static_cast<float>(subframes);
    expose_camera(t, ir_readout, rig.ir_left, SE3(), setup.proj_from_left, ir_w, &left);
    frame.depth_gt = left.centre.depth;
    if (rig.mode == SlMode::kStereo)
      expose_camera(t, ir_readout, rig.right, rig.left_from_right, proj_from_right, ir_w, &right);
    // The colour camera coincides with IR-left; with a clock offset or its own rolling shutter
    // it is its own render. Its other sub-frames are its centre warped through the centre's depth
    // (the colour camera has no geometry render of its own at those instants; the texture moves
    // a few pixels at most). The sub-frames are averaged and scaled by the exposure gain (x 1 / 1
    // leaves one sub-frame exact).
    const double tc = t + rgb_offset;
    const PinholeCamera& rc = rig.rgb;
    const bool own_rgb = rgb_offset != 0.0 || rgb_readout != ir_readout;
    if (own_rgb) {
      row_poses(tc, rc.height, rgb_readout, SE3(), &rgb_rows);
      caster.RenderRowsInto(rc, rgb_rows.world_from_cam, pool, RayCaster::kAllParts, &rgb_g);
      if (!rgb_lin.SameSize(rc.width, rc.height)) rgb_lin.Reset(rc.width, rc.height, Vec3f::Zero());
      rows(rc.height, [&](int y0, int y1) { shader.Rows(rgb_g, y0, y1, rgb_rows.eyes, &rgb_lin); });
    }
    const RowPoses& world_from_rgb = own_rgb ? rgb_rows : left.centre_rows;
    const DepthImage& rgb_depth = own_rgb ? rgb_g.depth : left.centre.depth;
    const Image<Vec3f>& lin = own_rgb ? rgb_lin : left.centre_linear;
    // The colour sub-frames: the centre's colour at cam.Project(rgb_from_sub * x_c) as for the
    // IR ones, through the colour centre's depth; with a rolling shutter row y's sub-frames are
    // at its own time. rgb_from_sub[k' * height + y] for the k'-th non-centre sub-frame.
    const int sub_rows = rgb_readout == 0.0 ? 1 : rc.height;
    std::vector<SE3> rgb_from_sub;
    for (int k = 0; k < subframes; ++k) {
      if (k == subframes / 2) continue;
      for (int y = 0; y < sub_rows; ++y)
        rgb_from_sub.push_back(world_from_rgb.world_from_cam[y].Inverse() *
                               traj.pose_at(tc + RowTime(y, rc.height, rgb_readout) + sub_dt[k]));
    }
    const float rgb_w = rgb_gain(tc) / static_cast<float>(subframes);
    frame.rgb.Reset(rc.width, rc.height);
    rows(rc.height, [&](int y0, int y1) {
      const size_t W = static_cast<size_t>(rc.width);
      RowScratch scratch;
      std::vector<Vec3f> sum(W);
      for (int y = y0; y < y1; ++y) {
        const float* depth = rgb_depth.row(y);
        const Vec3f* own = lin.row(y);
        std::copy(own, own + W, sum.begin());
        if (!rgb_from_sub.empty()) backproject_row(y, rgb_depth, rgb_bp, &scratch);
        for (size_t k = 0; k < rgb_from_sub.size(); k += static_cast<size_t>(sub_rows)) {
          const SE3& t_cs = rgb_from_sub[k + (sub_rows == 1 ? 0 : static_cast<size_t>(y))];
          transform_row(t_cs, rc, W, &scratch);
          for (size_t x = 0; x < W; ++x) {
            if (depth[x] > 0 && scratch.tz[x] > 1e-6) {
              sum[x] += ClampedBilinear(rc.width, rc.height, scratch.u[x], scratch.v[x])(lin);
            } else {
              sum[x] += own[x];
            }
          }
        }
        Rgb8* rgb_row = frame.rgb.row(y);
        for (size_t x = 0; x < W; ++x) {
          const Vec3f v = sum[x] * rgb_w;
          rgb_row[x] = Rgb8{srgb8(v.x()), srgb8(v.y()), srgb8(v.z())};
        }
      }
    });
    auto finish_ir = [&](Exposure* e, const SensorNoise& noise) {
      return ApplySensor(e->sum, sl, noise, &pool);
    };
    frame.ir_left = finish_ir(&left, noise_left);
    if (rig.mode == SlMode::kStereo) frame.ir_right = finish_ir(&right, noise_right);
    previous = std::move(frame);
    for (auto& job : writer.WriteFrameJobs(previous)) side_jobs.push_back(std::move(job));
    gt.push_back({previous.timestamp, world_from_left * rig.rgb_from_ir_left.Inverse()});
    if (progress) progress(f + 1, o.frames);
  }
  rows_with_side_jobs(0, [](int, int) {});  // the last frame's files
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
  report.rendered_rig = rig;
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
