#pragma once
// The geometry that turns a rectified disparity into depth and back.
//
// A rectified pair (IR-left + IR-right, or IR-left + the projector's virtual camera) shares fx,
// fy, cy and the rows, but the two principal points may sit at different columns (Middlebury
// calls cx_right - cx_left `doffs`). A point at depth z and IR-left column x lands at
//   x_left  = fx * X / z + cx_left,   x_right = fx * (X - B) / z + cx_right,
// so the disparity d = x_left - x_right = fx * B / z - (cx_right - cx_left) and
//   z = fx * B / (d + cx_offset),   cx_offset = cx_right - cx_left.
// A disparity is valid when d + cx_offset > 0 (the point lies in front of both cameras). In
// disparity images 0 marks an invalid pixel whatever the offset (the matchers never report 0).

namespace nsl::depth {

struct StereoGeometry {
  double fx_b = 0.0;       // fx * baseline (px * m)
  double cx_offset = 0.0;  // cx_right - cx_left (px)

  // fx_b / (d + cx_offset); 0 for d == 0 (the invalid marker) and where d + cx_offset <= 0.
  double Depth(double d) const {
    const double s = d + cx_offset;
    return d != 0.0 && s > 0.0 ? fx_b / s : 0.0;
  }
  // The disparity of depth z > 0: fx_b / z - cx_offset (may be <= 0 when cx_offset > 0).
  double Disparity(double z) const { return fx_b / z - cx_offset; }
};

}  // namespace nsl::depth
