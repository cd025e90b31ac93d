#pragma once
// A calibrated structured-light rig.
//
// - mode kProjector: IR-left camera + the projector, modelled as a virtual (rectified) camera that
//   "sees" the known pattern image; `right` is the projector.
// - mode kStereo: two rectified IR cameras (D435-like) with the projector between them; `right` is
//   IR-right.
// - mode kNone: an RGB-D sequence without IR (TUM RGB-D, Replica); only `rgb` is meaningful.
// Depth maps (ground truth, sensor, decoded-and-registered) are in the RGB camera frame, and
// trajectories hold world_from_rgb. Disparity d = u_left - u_right is in IR-left pixels:
// z = fx_ir * baseline / (d + right.cx - ir_left.cx). The principal points of a rectified pair may
// sit at different columns (Middlebury's `doffs` = cx_right - cx_left); a disparity is valid where
// d + right.cx - ir_left.cx > 0 (depth/stereo_geometry.h).

#include <string>

#include "nslslam/core/camera.h"
#include "nslslam/core/enum_names.h"
#include "nslslam/core/se3.h"

namespace nsl {

enum class SlMode { kProjector, kStereo, kNone };

template <>
struct EnumNames<SlMode> {
  static constexpr std::pair<SlMode, const char*> kNames[] = {
      {SlMode::kProjector, "projector"}, {SlMode::kStereo, "stereo"}, {SlMode::kNone, "none"}};
};

// A rolling shutter's convention (Rig::rgb_readout_ms, synthesis, tracking): image row y
// (continuous, pixel centres at integers) of an image of `height` rows is exposed this share of
// the readout time after the middle of the image (-0.5 at the top edge, +0.5 at the bottom).
inline double RollingShutterRowShare(double y, int height) { return (y + 0.5) / height - 0.5; }

struct Rig {
  SlMode mode = SlMode::kNone;
  PinholeCamera ir_left;
  PinholeCamera right;  // IR-right (stereo) or projector (projector mode)
  PinholeCamera rgb;
  SE3 left_from_right;  // ir_left_from_ir_right or ir_left_from_projector
  SE3 rgb_from_ir_left;
  double depth_scale = 5000.0;  // depth PNG units per metre (TUM: 5000)
  double fps = 30.0;
  // The colour camera's rolling shutter: its rows are read out over this time, first to last
  // (ms; 0 = a global shutter).
  double rgb_readout_ms = 0.0;

  bool has_ir() const { return mode != SlMode::kNone; }
  double baseline() const { return left_from_right.Translation().norm(); }
  // Validates every field, naming the bad one (e.g. "rig.ir_left.fx", "rig.depth_scale").
  void Validate() const;
};

}  // namespace nsl
