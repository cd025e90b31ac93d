#include "nslslam/synth/trajectory_gen.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>

#include "nslslam/core/error.h"

namespace nsl::synth {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Waypoint {
  Vec3 position;
  Vec3 target;
  bool plane = false;
};

Vec3 CatmullRom(const Vec3& p0, const Vec3& p1, const Vec3& p2, const Vec3& p3, double t) {
  const double t2 = t * t, t3 = t2 * t;
  return 0.5 * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 +
                (-p0 + 3 * p1 - 3 * p2 + p3) * t3);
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

  bool Visible(const Vec3& from, const Vec3& to) const {
    return !caster_.Occluded(from.cast<float>(), to.cast<float>(), 0.05f);
  }

  std::optional<Vec3> RandomFreePoint(double min_frac, double max_frac) {
    const Box3& r = scene_.room;
    const Vec3 size = r.sizes();
    for (int k = 0; k < 500; ++k) {
      const Vec3 p(r.min().x() + size.x() * U(min_frac, max_frac),
                   r.min().y() + size.y() * U(min_frac, max_frac), U(o_.min_height, o_.max_height));
      if (IsFree(caster_, p, o_.clearance)) return p;
    }
    return std::nullopt;
  }

  // A target on visible content, at least 1 m away, roughly at eye height or below.
  std::optional<Vec3> RandomTarget(const Vec3& from) {
    const Box3& r = scene_.room;
    for (int k = 0; k < 200; ++k) {
      const double yaw = U(-M_PI, M_PI), pitch = U(-35, 5) * kDeg;
      const Vec3 dir(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                     std::sin(pitch));
      const float t = caster_.Cast(from.cast<float>(), dir.cast<float>());
      if (!std::isfinite(t) || t < 1.0f) continue;
      const Vec3 hit = from + dir * static_cast<double>(t);
      // Prefer furniture and textured walls over the ceiling.
      if (hit.z() > r.max().z() - 0.05) continue;
      return hit;
    }
    return std::nullopt;
  }

  std::optional<std::vector<Waypoint>> Waypoints(double budget) {
    std::vector<Waypoint> w;
    auto start = RandomFreePoint(0.3, 0.7);
    if (!start) return std::nullopt;
    auto t0 = RandomTarget(*start);
    if (!t0) return std::nullopt;
    w.push_back({*start, *t0});
    double length = 0;
    bool plane_done = false;
    const Box3& plane = scene_.large_planes.empty() ? scene_.room : scene_.large_planes.front();
    int guard = 0;
    while (length < budget && guard++ < 200) {
      const Vec3& prev = w.back().position;
      if (!plane_done && length > 0.35 * budget && !scene_.large_planes.empty()) {
        // Two waypoints in front of the plane, looking at it head-on, sliding along it.
        const double dist = U(0.9, 1.3);
        const double x = plane.min().x() - dist;
        const double y = U(scene_.room.min().y() + 1.0, scene_.room.max().y() - 1.5);
        const double z = U(o_.min_height + 0.2, o_.max_height);
        const Vec3 a(x, y, z), b(x, y + U(0.4, 0.7), z);
        if (SegmentFree(prev, a) && SegmentFree(a, b)) {
          w.push_back({a, Vec3(plane.min().x(), a.y(), z - 0.1), true});
          w.push_back({b, Vec3(plane.min().x(), b.y(), z - 0.1), true});
          length += (a - prev).norm() + (b - a).norm();
          plane_done = true;
          continue;
        }
      }
      const double step = U(0.7, 1.4);
      const double yaw = U(-M_PI, M_PI);
      const Vec3 cand = prev + Vec3(step * std::cos(yaw), step * std::sin(yaw), U(-0.25, 0.25));
      if (cand.z() < o_.min_height || cand.z() > o_.max_height) continue;
      if (!SegmentFree(prev, cand)) continue;
      auto target = RandomTarget(cand);
      if (!target) continue;
      w.push_back({cand, *target});
      length += step;
    }
    if (!plane_done && !scene_.large_planes.empty()) return std::nullopt;
    // Loop: come back close to the start and look at the same target.
    const Vec3 back = w.front().position + Vec3(U(-0.08, 0.08), U(-0.08, 0.08), U(-0.04, 0.04));
    if (!SegmentFree(w.back().position, back)) return std::nullopt;
    w.push_back({back, w.front().target});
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

}  // namespace

void TrajectoryOptions::Validate() const {
  Require(frames >= 1, "synth.frames must be at least 1, got ", frames);
  Require(std::isfinite(fps) && fps > 0, "synth.fps must be positive, got ", fps);
  Require(nominal_speed > 0 && nominal_speed <= max_speed,
          "trajectory nominal_speed must be in (0, max_speed]");
  Require(max_angular_speed_deg > 0, "trajectory max_angular_speed_deg must be positive");
  Require(clearance >= 0, "trajectory clearance must be non-negative");
  Require(min_height < max_height, "trajectory min_height must be below max_height");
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
  const double omega = 0.7 * o.max_angular_speed_deg * kDeg;  // planning rate with a margin
  Planner planner(caster, o);
  for (int attempt = 0; attempt < 300; ++attempt) {
    auto wps = planner.Waypoints(budget);
    if (!wps) continue;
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
        const Vec3 tg = CatmullRom(at(s - 1).target, at(s).target, at(s + 1).target,
                                   at(s + 2).target, t);
        if (!IsFree(caster, p, o.clearance * 0.8)) {
          ok = false;
          break;
        }
        dense.push_back({p, LookAt(p, tg).Quaternion(), 0, at(s).plane && at(s + 1).plane});
      }
    }
    if (!ok) continue;
    dense.push_back({w.back().position, LookAt(w.back().position, w.back().target).Quaternion(), 0,
                     false});
    // Time-parameterise at the nominal speed and the planning angular rate.
    for (size_t i = 1; i < dense.size(); ++i) {
      const double dp = (dense[i].position - dense[i - 1].position).norm();
      const double dr = dense[i].rotation.angularDistance(dense[i - 1].rotation);
      dense[i].time = dense[i - 1].time + std::max({dp / o.nominal_speed, dr / omega, 1e-6});
    }
    const double natural = dense.back().time;
    // Stretch or compress to fit the requested duration. Compressing raises speeds; allow it only
    // while the hard limits still hold (with margin), else plan a shorter path.
    const double speedup = natural / std::max(duration, 1e-9);
    const double max_speedup = std::min(0.9 * o.max_speed / o.nominal_speed,
                                        0.9 * o.max_angular_speed_deg * kDeg / omega);
    if (speedup > max_speedup && o.frames > 1) {
      budget *= 0.85 * max_speedup / speedup;
      continue;
    }
    const double scale = o.frames > 1 ? duration / natural : 0.0;
    for (auto& d : dense) d.time *= scale;

    GeneratedTrajectory out;
    std::mt19937 jrng(o.seed * 97u + 5u);
    std::uniform_real_distribution<double> uf(0.4, 2.5), up(0, 2 * M_PI);
    double freq[6][3], phase[6][3];
    for (int a = 0; a < 6; ++a)
      for (int k = 0; k < 3; ++k) freq[a][k] = uf(jrng), phase[a][k] = up(jrng);
    size_t j = 0;
    for (int f = 0; f < o.frames; ++f) {
      const double t = f / o.fps;
      while (j + 2 < dense.size() && dense[j + 1].time < t) ++j;
      const DenseSample& a = dense[j];
      const DenseSample& b = dense[std::min(j + 1, dense.size() - 1)];
      const double s =
          b.time > a.time ? std::clamp((t - a.time) / (b.time - a.time), 0.0, 1.0) : 0.0;
      const Vec3 p = a.position + s * (b.position - a.position);
      const Quat q = a.rotation.slerp(s, b.rotation);
      Vec6 jit;
      for (int ax = 0; ax < 6; ++ax) {
        double v = 0;
        for (int k = 0; k < 3; ++k) v += std::sin(2 * M_PI * freq[ax][k] * t + phase[ax][k]) / 3;
        jit[ax] = v * (ax < 3 ? o.jitter_rotation_deg * kDeg : o.jitter_position);
      }
      const SE3 pose = SE3(q, p) * SE3::Exp(jit);
      out.poses.push_back({t, pose});
      if (a.plane) {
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
  Fail("could not plan a collision-free trajectory in this scene (", o.frames, " frames)");
}

}  // namespace nsl::synth
