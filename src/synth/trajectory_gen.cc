#include "nslslam/synth/trajectory_gen.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <random>

#include "nslslam/core/error.h"

namespace nsl::synth {
namespace {

constexpr double kDeg = M_PI / 180.0;
// The field of view the plane segment is checked with: the presets' 75 degrees horizontal with a
// margin, and a vertical extent that covers 16:9 and 4:3 images.
constexpr double kPlaneCheckHfov = 79.0;
constexpr double kPlaneCheckVfov = 62.0;

struct Waypoint {
  Vec3 position;
  double yaw = 0, pitch = 0;  // look direction (yaw unwrapped along the tour)
  bool plane = false;
};

Vec3 Direction(double yaw, double pitch) {
  return Vec3(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw), std::sin(pitch));
}

// The angle equal to `a` modulo 2 pi that is closest to `ref`.
double Unwrap(double a, double ref) { return a + 2 * M_PI * std::round((ref - a) / (2 * M_PI)); }

double CatmullRom(double p0, double p1, double p2, double p3, double t) {
  const double t2 = t * t, t3 = t2 * t;
  return 0.5 * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 +
                (-p0 + 3 * p1 - 3 * p2 + p3) * t3);
}

Vec3 CatmullRom(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3, double t) {
  Vec3 r;
  for (int k = 0; k < 3; ++k) r[k] = CatmullRom(p0[k], p1[k], p2[k], p3[k], t);
  return r;
}

class Planner {
 public:
  Planner(const RayCaster& caster, const TrajectoryOptions& o)
      : caster_(caster), scene_(caster.scene()), o_(o), rng_(o.seed * 2654435761u + 12345u) {}

  double U(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }

  bool SegmentFree(const Vec3& a, const Vec3& b) const {
    const int n = std::max(2, static_cast<int>((b - a).norm() / 0.05));
    for (int i = 0; i <= n; ++i) {
      if (!IsFree(caster_, a + (b - a) * (static_cast<double>(i) / n), o_.clearance)) return false;
    }
    return true;
  }

  // A free point with x in [x0, x1] and y in the middle 40 % of the room.
  std::optional<Vec3> RandomFreePoint(double x0, double x1) {
    const Box3& r = scene_.room;
    const Vec3 size = r.sizes();
    for (int k = 0; k < 500; ++k) {
      const Vec3 p(U(x0, x1), r.min().y() + size.y() * U(0.3, 0.7),
                   U(o_.min_height, o_.max_height));
      if (IsFree(caster_, p, o_.clearance)) return p;
    }
    return std::nullopt;
  }

  // Fraction of 9 rays across the central part of a view that hit a large untextured plane.
  double PlaneFraction(const Vec3& from, double yaw, double pitch) const {
    if (scene_.large_planes.empty()) return 0.0;
    int hits = 0;
    for (int i = -1; i <= 1; ++i)
      for (int j = -1; j <= 1; ++j) {
        const Vec3 dir = Direction(yaw + 0.45 * i, pitch + 0.3 * j);
        const float t = caster_.Cast(from.cast<float>(), dir.cast<float>());
        if (!std::isfinite(t)) continue;
        const Vec3 hit = from + dir * static_cast<double>(t);
        for (const Box3& b : scene_.large_planes) {
          if (b.exteriorDistance(hit) < 0.02) {
            ++hits;
            break;
          }
        }
      }
    return hits / 9.0;
  }

  // A view direction near `prev_yaw` (within max_turn) that sees content at least 1 m away, not
  // the ceiling, and mostly not the large untextured plane (which only the plane segment faces).
  std::optional<std::pair<double, double>> RandomView(const Vec3& from, double prev_yaw,
                                                      double max_turn) {
    const Box3& r = scene_.room;
    for (int k = 0; k < 300; ++k) {
      const double yaw = prev_yaw + U(-max_turn, max_turn), pitch = U(-30, 0) * kDeg;
      const Vec3 dir = Direction(yaw, pitch);
      const float t = caster_.Cast(from.cast<float>(), dir.cast<float>());
      if (!std::isfinite(t) || t < 1.0f) continue;
      if ((from + dir * static_cast<double>(t)).z() > r.max().z() - 0.05) continue;
      if (PlaneFraction(from, yaw, pitch) > 0.34) continue;
      return std::pair{yaw, pitch};
    }
    return std::nullopt;
  }

  std::optional<std::vector<Waypoint>> Waypoints(double budget) {
    std::vector<Waypoint> w;
    // Start within a short walk of the large plane (the +x wall for presets) so that the tour can
    // visit it and still come back within the limits of a 10 s sequence, looking sideways (along
    // the wall, +-y) at textured content: facing the plane later is a turn of about 90 degrees.
    const Box3& room = scene_.room;
    const double near_plane = scene_.large_planes.empty()
                                  ? room.min().x() + 0.3 * room.sizes().x()
                                  : scene_.large_planes.front().min().x() - 2.8;
    auto start = RandomFreePoint(
        std::max(room.min().x(), near_plane),
        std::max(room.min().x(), near_plane) + std::min(1.4, 0.4 * room.sizes().x()));
    if (!start) return std::nullopt;
    const double side = U(0, 1) < 0.5 ? 0.5 * M_PI : -0.5 * M_PI;
    auto v0 = scene_.large_planes.empty()
                  ? RandomView(*start, U(-M_PI, M_PI), M_PI)
                  : RandomView(*start, side + 0.2 * (side > 0 ? 1 : -1), 35 * kDeg);
    if (!v0) return std::nullopt;
    w.push_back({*start, v0->first, v0->second});
    double length = 0;
    bool plane_done = false;
    const bool need_plane = !scene_.large_planes.empty();
    int guard = 0;
    // The tour's length counts the walk back to the start.
    auto tour = [&] { return length + (w.back().position - w.front().position).norm(); };
    while ((tour() < budget || (need_plane && !plane_done)) && guard++ < 200) {
      const Waypoint prev = w.back();  // a copy: w grows below
      if (need_plane && !plane_done && (length >= 0.3 * budget || tour() >= 0.6 * budget)) {
        // The geometrically weak views of real rooms: close to the plain wall, facing it, sliding
        // along it, with a strip of (textured) floor at the bottom of the view and nothing else
        // in sight. Depth alone leaves the slide (along the wall-floor line) unobserved; only the
        // floor's texture pins it. Four collinear waypoints with one orientation, so that the
        // spline between the middle two (the segment) is straight and does not turn.
        const Box3& plane = scene_.large_planes.front();
        const double dist = U(1.0, 1.25);
        const double x = plane.min().x() - dist;
        // Inside the bare bay when the scene has one (the fan check below is the judge).
        const Box3& bay = scene_.plane_bay;
        const double y0 = bay.isEmpty() ? scene_.room.min().y() + 1.0 : bay.min().y() + 1.1;
        const double y1 = bay.isEmpty() ? scene_.room.max().y() - 1.5 : bay.max().y() - 1.8;
        const double y = U(y0, std::max(y0, y1));
        const double z = U(o_.min_height, o_.min_height + 0.3);
        const double lead = 0.15, slide = U(0.25, 0.4);
        const Vec3 a0(x, y, z), a(x, y + lead, z), b(x, y + lead + slide, z),
            b0(x, y + 2 * lead + slide, z);
        // Pitch: the wall-floor line 11-15 degrees below the optical axis (about the lowest
        // quarter of the image is floor at the presets' 75 degree field of view).
        const double below = std::atan2(z - scene_.room.min().z(), dist);
        const double yaw = Unwrap(U(-4, 4) * kDeg, prev.yaw), pitch = -(below - U(11, 15) * kDeg);
        auto weak = [&](const Vec3& p) {
          const ViewContent v = ViewContentOf(caster_, LookAt(p, p + Direction(yaw, pitch)),
                                              kPlaneCheckHfov, kPlaneCheckVfov);
          return v.other == 0 && v.floor >= 0.1 && v.floor <= 0.45;
        };
        if (weak(a0) && weak(b0) && weak(0.5 * (a + b)) && SegmentFree(prev.position, a0) &&
            SegmentFree(a0, b0)) {
          w.push_back({a0, yaw, pitch});
          w.push_back({a, yaw, pitch, true});
          w.push_back({b, yaw, pitch, true});
          w.push_back({b0, yaw, pitch});
          length += (a0 - prev.position).norm() + (b0 - a0).norm();
          plane_done = true;
          continue;
        }
      }
      const double step = U(0.6, 1.2);
      const double heading = U(-M_PI, M_PI);
      const Vec3 cand =
          prev.position + Vec3(step * std::cos(heading), step * std::sin(heading), U(-0.2, 0.2));
      if (cand.z() < o_.min_height || cand.z() > o_.max_height) continue;
      if (!SegmentFree(prev.position, cand)) continue;
      auto view = RandomView(cand, prev.yaw, 70 * kDeg);
      if (!view) continue;
      w.push_back({cand, view->first, view->second});
      length += step;
    }
    if (need_plane && !plane_done) return std::nullopt;
    // Loop: come back close to the start and look the same way.
    const Vec3 back = w.front().position + Vec3(U(-0.08, 0.08), U(-0.08, 0.08), U(-0.04, 0.04));
    if (!SegmentFree(w.back().position, back)) return std::nullopt;
    w.push_back({back, Unwrap(w.front().yaw, w.back().yaw), w.front().pitch});
    return w;
  }

  const RayCaster& caster_;
  const Scene& scene_;
  const TrajectoryOptions& o_;
  std::mt19937 rng_;
};

struct DenseSample {
  Vec3 position;
  Quat rotation;
  double time = 0;
  bool plane = false;
};

struct FastTurn {
  double start = 0, length = 0, angle = 0;  // s, s, rad (signed)
};

// The time-parameterised spline plus fast turns and tremor, evaluable at any time.
struct Path {
  std::vector<DenseSample> dense;
  std::vector<FastTurn> turns;
  double freq[6][3] = {}, phase[6][3] = {};
  double jitter_rotation = 0, jitter_position = 0;

  // The dense interval [j, j + 1] holding t: the first j with dense[j + 1].time >= t, at most
  // the last interval.
  size_t Interval(double t) const {
    if (dense.size() < 2) return 0;
    const auto it = std::lower_bound(dense.begin() + 1, dense.end(), t,
                                     [](const DenseSample& d, double v) { return d.time < v; });
    return std::min(static_cast<size_t>(it - dense.begin()) - 1, dense.size() - 2);
  }
  bool PlaneAt(double t) const { return dense[Interval(t)].plane; }

  SE3 PoseAt(double t) const {
    const size_t j = Interval(t);
    const DenseSample& a = dense[j];
    const DenseSample& b = dense[std::min(j + 1, dense.size() - 1)];
    const double s = b.time > a.time ? std::clamp((t - a.time) / (b.time - a.time), 0.0, 1.0) : 0.0;
    const Vec3 p = a.position + s * (b.position - a.position);
    const Quat q = a.rotation.slerp(s, b.rotation);
    Vec6 jit;
    for (int ax = 0; ax < 6; ++ax) {
      double v = 0;
      for (int k = 0; k < 3; ++k) v += std::sin(2 * M_PI * freq[ax][k] * t + phase[ax][k]) / 3;
      jit[ax] = v * (ax < 3 ? jitter_rotation : jitter_position);
    }
    SE3 pose = SE3(q, p);
    for (const FastTurn& turn : turns) {
      if (t <= turn.start || t >= turn.start + turn.length) continue;
      const double w = std::sin(M_PI * (t - turn.start) / turn.length);
      // About the camera's y axis (down): a glance sideways, the position unchanged.
      pose = pose * SE3::Rot(Vec3(0, turn.angle * w * w, 0));
    }
    return pose * SE3::Exp(jit);
  }
};

}  // namespace

void TrajectoryOptions::Validate() const {
  Require(frames >= 1, "synth.frames must be at least 1, got ", frames);
  Require(std::isfinite(fps) && fps > 0, "synth.fps must be positive, got ", fps);
  Require(nominal_speed > 0 && nominal_speed <= max_speed,
          "trajectory nominal_speed must be in (0, max_speed]");
  Require(max_angular_speed_deg > 0, "trajectory max_angular_speed_deg must be positive");
  Require(clearance >= 0, "trajectory clearance must be non-negative");
  Require(min_height < max_height, "trajectory min_height must be below max_height");
  Require(std::isfinite(jitter_max_hz) && jitter_max_hz >= 0.4 && jitter_max_hz <= 30,
          "trajectory jitter_max_hz must be in [0.4, 30], got ", jitter_max_hz);
  Require(std::isfinite(fast_turn_rate_hz) && fast_turn_rate_hz >= 0 && fast_turn_rate_hz <= 5,
          "trajectory fast_turn_rate_hz must be in [0, 5], got ", fast_turn_rate_hz);
  Require(fast_turn_rate_hz == 0 ||
              (fast_turn_peak_deg_s > 0 && fast_turn_peak_deg_s < max_angular_speed_deg),
          "trajectory fast_turn_peak_deg_s must be in (0, max_angular_speed_deg), got ",
          fast_turn_peak_deg_s);
  Require(fast_turn_rate_hz == 0 || (fast_turn_deg > 0 && fast_turn_deg <= 120),
          "trajectory fast_turn_deg must be in (0, 120], got ", fast_turn_deg);
}

bool IsFree(const RayCaster& caster, const Vec3& p, double clearance) {
  const Scene& scene = caster.scene();
  if (!scene.boxes_describe_free_space) {
    if (!scene.room.contains(p)) return false;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const Vec3f d = Vec3f(dx, dy, dz).normalized();
          const float t = caster.Cast(p.cast<float>(), d);
          if (!std::isfinite(t) || t < clearance) return false;
        }
    return true;
  }
  const Vec3 c = Vec3::Constant(clearance);
  const Box3 inner(scene.room.min() + c, scene.room.max() - c);
  if (!inner.contains(p)) return false;
  for (const Box3& b : scene.obstacles) {
    const Box3 grown(b.min() - c, b.max() + c);
    if (grown.contains(p)) return false;
  }
  return true;
}

ViewContent ViewContentOf(const RayCaster& caster, const SE3& world_from_cam, double hfov_deg,
                          double vfov_deg, int nx, int ny) {
  Require(nx >= 2 && ny >= 2, "ViewContentOf: need at least 2 x 2 rays");
  const Scene& scene = caster.scene();
  const Mat3 R = world_from_cam.Rotation();
  const Vec3 o = world_from_cam.Translation();
  const double tx = std::tan(0.5 * hfov_deg * kDeg), ty = std::tan(0.5 * vfov_deg * kDeg);
  int plane = 0, floor = 0, other = 0;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const double u = -1 + 2.0 * i / (nx - 1), v = -1 + 2.0 * j / (ny - 1);
      const Vec3 dir = (R * Vec3(u * tx, v * ty, 1)).normalized();
      const float t = caster.Cast(o.cast<float>(), dir.cast<float>());
      if (!std::isfinite(t)) {
        ++other;
        continue;
      }
      const Vec3 hit = o + dir * static_cast<double>(t);
      bool on_plane = false;
      for (const Box3& b : scene.large_planes)
        on_plane = on_plane || b.exteriorDistance(hit) < 0.02;
      if (on_plane)
        ++plane;
      else if (hit.z() < scene.room.min().z() + 0.02)
        ++floor;
      else
        ++other;
    }
  const double n = static_cast<double>(nx * ny);
  return {plane / n, floor / n, other / n};
}

SE3 LookAt(const Vec3& position, const Vec3& target) {
  const Vec3 z = (target - position).normalized();
  Vec3 up(0, 0, 1);
  if (std::abs(z.dot(up)) > 0.99) up = Vec3(0, 1, 0);
  const Vec3 x = z.cross(up).normalized();
  const Vec3 y = z.cross(x);
  Mat3 R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  return SE3(R, position);
}

GeneratedTrajectory GenerateTrajectory(const RayCaster& caster, const TrajectoryOptions& o) {
  o.Validate();
  const double duration = (o.frames - 1) / o.fps;
  double budget = std::max(0.6, o.nominal_speed * duration);
  const double omega = 0.6 * o.max_angular_speed_deg * kDeg;  // planning rate with a margin
  Planner planner(caster, o);
  int fail_wp = 0, fail_dense = 0, fail_speed = 0, fail_valid = 0;
  for (int attempt = 0; attempt < 300; ++attempt) {
    auto wps = planner.Waypoints(budget);
    if (!wps) {
      ++fail_wp;
      continue;
    }
    const auto& w = *wps;
    // Dense spline through positions and targets.
    std::vector<DenseSample> dense;
    bool ok = true;
    const int n = static_cast<int>(w.size());
    auto at = [&](int i) { return w[std::clamp(i, 0, n - 1)]; };
    for (int s = 0; s + 1 < n && ok; ++s) {
      const int steps = 60;
      for (int k = 0; k < steps; ++k) {
        const double t = static_cast<double>(k) / steps;
        const Vec3 p = CatmullRom(at(s - 1).position, at(s).position, at(s + 1).position,
                                  at(s + 2).position, t);
        const double yaw = CatmullRom(at(s - 1).yaw, at(s).yaw, at(s + 1).yaw, at(s + 2).yaw, t);
        const double pitch =
            CatmullRom(at(s - 1).pitch, at(s).pitch, at(s + 1).pitch, at(s + 2).pitch, t);
        if (!IsFree(caster, p, o.clearance * 0.8)) {
          ok = false;
          break;
        }
        dense.push_back({p, LookAt(p, p + Direction(yaw, pitch)).Quaternion(), 0,
                         at(s).plane && at(s + 1).plane});
      }
    }
    if (!ok) {
      ++fail_dense;
      continue;
    }
    dense.push_back(
        {w.back().position,
         LookAt(w.back().position, w.back().position + Direction(w.back().yaw, w.back().pitch))
             .Quaternion(),
         0, false});
    // Time-parameterise at the nominal speed and the planning angular rate.
    for (size_t i = 1; i < dense.size(); ++i) {
      const double dp = (dense[i].position - dense[i - 1].position).norm();
      const double dr = dense[i].rotation.angularDistance(dense[i - 1].rotation);
      dense[i].time = dense[i - 1].time + std::max({dp / o.nominal_speed, dr / omega, 1e-6});
    }
    const double natural = dense.back().time;
    // Fit the tour to the requested duration: stretch it, or compress it while the hard limits
    // still hold with a margin. A tour too long for the sequence is planned shorter; for short
    // sequences (or when that keeps failing) it is played at its natural pace and cut.
    const double speedup = natural / std::max(duration, 1e-9);
    const double max_speedup =
        std::min(0.9 * o.max_speed / o.nominal_speed, 0.9 * o.max_angular_speed_deg * kDeg / omega);
    double scale = 1.0;
    if (o.frames <= 1) {
      scale = 0.0;
    } else if (speedup <= max_speedup) {
      scale = duration / natural;
    } else if (duration >= 8.0 && attempt < 150) {
      budget *= std::max(0.5, 0.9 * max_speedup / speedup);
      ++fail_speed;
      continue;
    }
    for (auto& d : dense) d.time *= scale;

    GeneratedTrajectory out;
    auto path = std::make_shared<Path>();
    path->dense = std::move(dense);
    std::mt19937 jrng(o.seed * 97u + 5u);
    std::uniform_real_distribution<double> uf(0.4, o.jitter_max_hz), up(0, 2 * M_PI);
    for (int a = 0; a < 6; ++a)
      for (int k = 0; k < 3; ++k) path->freq[a][k] = uf(jrng), path->phase[a][k] = up(jrng);
    path->jitter_rotation = o.jitter_rotation_deg * kDeg;
    path->jitter_position = o.jitter_position;
    // Fast turns get their own generator, drawn afresh per attempt: an attempt whose turns land
    // on a fast stretch of the path (over the limit) is retried with other turn times. The plane
    // segment keeps its steady view.
    if (o.fast_turn_rate_hz > 0 && duration > 0) {
      double plane0 = 1e30, plane1 = -1e30;
      for (const DenseSample& d : path->dense)
        if (d.plane) plane0 = std::min(plane0, d.time), plane1 = std::max(plane1, d.time);
      std::mt19937 trng(o.seed * 131u + 17u + static_cast<uint32_t>(attempt) * 7919u);
      std::exponential_distribution<double> gap(o.fast_turn_rate_hz);
      std::uniform_real_distribution<double> u01(0, 1);
      for (double t0 = 0.5 + gap(trng); t0 < duration;) {
        const double amp = o.fast_turn_deg * kDeg * (0.5 + 0.5 * u01(trng));
        // amp * sin^2(pi s / T) peaks at amp * pi / T.
        const double len = amp * M_PI / (o.fast_turn_peak_deg_s * kDeg);
        const bool clear = t0 + len < plane0 - 0.2 || t0 > plane1 + 0.2;
        if (t0 + len < duration && clear)
          path->turns.push_back({t0, len, u01(trng) < 0.5 ? -amp : amp});
        t0 += len + gap(trng);
      }
    }
    out.fast_turns = static_cast<int>(path->turns.size());
    out.pose_at = [path](double t) { return path->PoseAt(t); };
    for (int f = 0; f < o.frames; ++f) {
      const double t = f / o.fps;
      out.poses.push_back({t, path->PoseAt(t)});
      if (path->PlaneAt(t)) {
        if (out.plane_segment_begin < 0) out.plane_segment_begin = f;
        out.plane_segment_end = f + 1;
      }
    }
    // Hard checks: free space and speed limits (jitter included).
    bool valid = true;
    for (int f = 0; f < o.frames && valid; ++f) {
      valid = IsFree(caster, out.poses[f].world_from_cam.Translation(), 0.5 * o.clearance);
      if (f > 0 && valid) {
        const SE3 rel = out.poses[f - 1].world_from_cam.Inverse() * out.poses[f].world_from_cam;
        valid = rel.TranslationNorm() * o.fps <= o.max_speed &&
                rel.AngleRad() * o.fps <= o.max_angular_speed_deg * kDeg;
      }
    }
    if (!valid) {
      ++fail_valid;
      budget *= 0.9;
      continue;
    }
    // The loop frame: the latest frame close to frame 0.
    const Vec3 p0 = out.poses.front().world_from_cam.Translation();
    for (int f = o.frames - 1; f > o.frames / 2; --f) {
      if ((out.poses[f].world_from_cam.Translation() - p0).norm() < 0.25) {
        out.loop_frame = f;
        break;
      }
    }
    return out;
  }
  Fail("could not plan a collision-free trajectory in this scene (", o.frames,
       " frames; failed attempts: ", fail_wp, " waypoints, ", fail_dense, " spline, ", fail_speed,
       " speed, ", fail_valid, " checks)");
}

}  // namespace nsl::synth
