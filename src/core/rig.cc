#include "nslslam/core/rig.h"

#include <cmath>

#include "nslslam/core/error.h"

namespace nsl {

void Rig::Validate() const {
  rgb.Validate("rig.rgb");
  Require(std::isfinite(depth_scale) && depth_scale > 0, "rig.depth_scale must be positive, got ",
          depth_scale);
  Require(std::isfinite(fps) && fps > 0, "rig.fps must be positive, got ", fps);
  Require(std::isfinite(rgb_readout_ms) && rgb_readout_ms >= 0 && rgb_readout_ms <= 100,
          "rig.rgb_readout_ms must be in [0, 100], got ", rgb_readout_ms);
  Require(rgb_from_ir_left.AllFinite(), "rig.rgb_from_ir_left must be finite");
  if (!has_ir()) return;
  ir_left.Validate("rig.ir_left");
  right.Validate(mode == SlMode::kStereo ? "rig.ir_right" : "rig.projector");
  Require(left_from_right.AllFinite(), "rig.left_from_right must be finite");
  Require(baseline() > 1e-4, "rig baseline must be positive, got ", baseline(), " m");
}

}  // namespace nsl
