#pragma once
// Helpers shared by the eval tests: synthetic trajectories and error-message checks.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <string>

#include "nslslam/core/error.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/trajectory.h"
#include "../test_util.h"

namespace nsl::eval::test {

// Runs fn, expecting a one-line nsl::Error whose message contains `needle`.
inline void ExpectError(const std::function<void()>& fn, const std::string& needle) {
  nsl::test::ExpectErrorContaining(fn, {needle});
}

// A smooth, well-excited camera path sampled at `hz` from t0: a Lissajous-like curve with a
// slowly turning orientation.
inline Trajectory SmoothTrajectory(int n, double hz = 30.0, double t0 = 100.0) {
  Trajectory traj;
  for (int k = 0; k < n; ++k) {
    const double t = k / hz;
    const Vec3 p(0.8 * std::sin(0.7 * t), 0.5 * std::cos(0.4 * t) - 0.5,
                 0.3 * std::sin(1.1 * t) + 0.1 * t);
    const Vec3 w(0.2 * std::sin(0.5 * t), 0.3 * t, 0.1 * std::cos(0.8 * t));
    traj.push_back({t0 + t, SE3(so3::Exp(w), p)});
  }
  return traj;
}

inline double RotationDistanceRad(const SE3& a, const SE3& b) {
  return (a.Inverse() * b).AngleRad();
}

inline std::string SharedTrajectory(const std::string& name) {
  return std::string(NSL_SHARED_DIR) + "/data/trajectories/" + name;
}

inline bool FileExists(const std::string& path) { return std::filesystem::exists(path); }

}  // namespace nsl::eval::test
