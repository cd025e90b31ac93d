#pragma once
// Hand-held-like camera trajectories through a scene's free space: a smooth spline through
// waypoints that look at content, with one segment facing the large untextured wall (close to it:
// nothing but the wall and a strip of floor in view, a geometrically weak view) and a return
// close to the starting viewpoint (a loop), time-parameterised under speed limits, plus a small
// smooth jitter (hand tremor).

#include <cstdint>
#include <functional>

#include "nslslam/core/trajectory.h"
#include "nslslam/synth/raycaster.h"

namespace nsl::synth {

struct TrajectoryOptions {
  int frames = 300;
  double fps = 30.0;
  double nominal_speed = 0.25;                // m/s, typical walking-with-camera pace
  double max_speed = 0.5;                     // m/s, never exceeded
  double max_angular_speed_deg = 60;          // deg/s, never exceeded
  double clearance = 0.35;                    // m kept from walls and furniture
  double min_height = 0.9, max_height = 1.7;  // camera height range (m)
  double jitter_position = 0.002;             // m (amplitude)
  double jitter_rotation_deg = 0.15;          // deg (amplitude)
  double jitter_max_hz = 2.5;  // tremor frequencies are drawn from [0.4, jitter_max_hz]
  // Occasional fast turns (a hand-held glance away and back, about the camera's vertical axis):
  // their mean rate (per second, 0 = none), peak angular speed and largest amplitude; each turn's
  // amplitude is drawn from [0.5, 1] x fast_turn_deg and its duration set so it peaks at the rate.
  double fast_turn_rate_hz = 0.0;
  double fast_turn_peak_deg_s = 150.0;
  double fast_turn_deg = 50.0;
  uint32_t seed = 0;

  void Validate() const;
};

struct GeneratedTrajectory {
  Trajectory poses;              // world_from_cam (OpenCV camera axes), t = i / fps
  int plane_segment_begin = -1;  // frames [begin, end) face the large untextured plane
  int plane_segment_end = -1;
  int loop_frame = -1;  // a late frame whose viewpoint is close to frame 0's
  int fast_turns = 0;   // fast turns in the trajectory
  // The continuous path (spline, turns and tremor) at any time t in seconds; poses[i] is its
  // sample at i / fps. Sub-frame renders (motion blur, a colour camera's time offset) use it;
  // outside [0, duration] it holds the end poses of the spline (the tremor goes on).
  std::function<SE3(double)> pose_at;
};

// Throws nsl::Error if no collision-free trajectory is found for the scene.
GeneratedTrajectory GenerateTrajectory(const RayCaster& caster, const TrajectoryOptions& options);

// True when p keeps `clearance` from everything: for procedural scenes, inside the room shrunk by
// it and outside every obstacle box grown by it; for user meshes, every one of 26 probe rays hits
// the mesh (p is enclosed) and none closer than the clearance.
bool IsFree(const RayCaster& caster, const Vec3& p, double clearance);

// What an nx x ny fan of rays over a pinhole field of view (camera axes: x right, y down, z
// forward) hits: fractions on the scene's large untextured planes, on the floor (within 2 cm of
// the room's bottom) and on anything else (misses included).
struct ViewContent {
  double plane = 0, floor = 0, other = 0;
};
ViewContent ViewContentOf(const RayCaster& caster, const SE3& world_from_cam, double hfov_deg,
                          double vfov_deg, int nx = 17, int ny = 11);

// A camera pose at `position` looking at `target` with world +z up (camera y points down).
SE3 LookAt(const Vec3& position, const Vec3& target);

}  // namespace nsl::synth
