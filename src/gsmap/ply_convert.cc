#include "nslslam/gsmap/ply_convert.h"

#include "nslslam/core/error.h"

namespace nsl::gsmap {

io::GaussianCloud ToGaussianCloud(const GaussianParams& p) {
  io::GaussianCloud c;
  const size_t n = p.size();
  c.positions = p.means;
  c.log_scales = p.log_scales;
  c.rotations = p.rotations;
  c.opacity_logits = p.opacity_logits;
  c.f_dc.resize(n);
  for (size_t i = 0; i < n; ++i) c.f_dc[i] = io::RgbToShDc(p.colors[i]);
  return c;
}

GaussianParams FromGaussianCloud(const io::GaussianCloud& c) {
  GaussianParams p;
  for (size_t i = 0; i < c.size(); ++i) {
    p.Append(c.positions[i], c.log_scales[i], c.rotations[i], c.opacity_logits[i],
             io::ShDcToRgb(c.f_dc[i]));
  }
  p.Validate();
  return p;
}

}  // namespace nsl::gsmap
