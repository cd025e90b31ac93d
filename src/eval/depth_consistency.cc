#include "nslslam/eval/depth_consistency.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "nslslam/core/error.h"

namespace nsl::eval {

std::vector<int> ConsistencyOptions::BaselineList() const {
  std::istringstream in(baselines);
  std::vector<int> out;
  std::string word;
  while (in >> word) {
    size_t used = 0;
    int b = 0;
    try {
      b = std::stoi(word, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    Require(used == word.size() && b >= 1 && b <= 100000, "baselines: '", word,
            "' is not a whole number of frames in [1, 100000]");
    Require(out.empty() || b > out.back(), "baselines must be ascending, got '", baselines, "'");
    out.push_back(b);
  }
  Require(!out.empty(), "baselines: give at least one pair distance in frames");
  return out;
}

void ConsistencyOptions::Validate() const {
  BaselineList();
  Require(pixel_stride >= 1 && pixel_stride <= 64, "pixel_stride must be in [1, 64]");
  Require(std::isfinite(inlier_distance) && inlier_distance > 0 && inlier_distance <= 1,
          "inlier_distance must be in (0, 1] m");
  Require(std::isfinite(min_depth) && min_depth >= 0, "min_depth must be finite and >= 0");
  Require(std::isfinite(max_depth) && max_depth > min_depth, "max_depth must exceed min_depth");
  Require(std::isfinite(suspect_factor) && suspect_factor >= 1, "suspect_factor must be >= 1");
  Require(std::isfinite(suspect_margin) && suspect_margin >= 0, "suspect_margin must be >= 0");
}

PairAgreement MeasurePairAgreement(const DepthImage& a, const DepthImage& b,
                                   const PinholeCamera& camera, const SE3& a_from_b,
                                   const ConsistencyOptions& o) {
  Require(a.width() == camera.width && a.height() == camera.height && b.width() == a.width() &&
              b.height() == a.height(),
          "depth consistency: depth images of ", a.width(), "x", a.height(), " and ", b.width(),
          "x", b.height(), " for a ", camera.width, "x", camera.height, " camera");
  const Mat3 R = a_from_b.Rotation();
  const Vec3& t = a_from_b.Translation();
  const auto in_range = [&o](float z) { return z > o.min_depth && z < o.max_depth; };
  std::vector<double> errors;
  for (int v = 0; v < b.height(); v += o.pixel_stride) {
    for (int u = 0; u < b.width(); u += o.pixel_stride) {
      const float z = b(u, v);
      if (!in_range(z)) continue;
      const Vec3 p(((u - camera.cx) / camera.fx) * z, ((v - camera.cy) / camera.fy) * z, z);
      const Vec3 q = R * p + t;
      if (!(q.z() > 0)) continue;
      const double ua = camera.fx * q.x() / q.z() + camera.cx;
      const double va = camera.fy * q.y() / q.z() + camera.cy;
      const int iu = static_cast<int>(std::lround(ua)), iv = static_cast<int>(std::lround(va));
      if (iu < 0 || iv < 0 || iu >= a.width() || iv >= a.height()) continue;
      const float za = a(iu, iv);
      if (!in_range(za)) continue;
      errors.push_back(std::abs(za - q.z()));
    }
  }
  PairAgreement r;
  r.count = static_cast<int>(errors.size());
  if (errors.empty()) return r;
  const size_t mid = errors.size() / 2;
  std::nth_element(errors.begin(), errors.begin() + mid, errors.end());
  r.median_abs_error = errors[mid];
  r.inlier_fraction =
      static_cast<double>(std::count_if(errors.begin(), errors.end(),
                                        [&o](double e) { return e < o.inlier_distance; })) /
      errors.size();
  return r;
}

BaselineAgreement Summarize(int baseline, const std::vector<PairAgreement>& pairs) {
  BaselineAgreement s;
  s.baseline = baseline;
  std::vector<double> medians;
  for (const PairAgreement& p : pairs) {
    if (!p.measured()) continue;
    medians.push_back(p.median_abs_error);
    s.inlier_fraction += p.inlier_fraction;
  }
  s.pairs = static_cast<int>(medians.size());
  if (medians.empty()) return s;
  s.inlier_fraction /= s.pairs;
  const size_t mid = medians.size() / 2;
  std::nth_element(medians.begin(), medians.begin() + mid, medians.end());
  s.median_abs_error = medians[mid];
  return s;
}

}  // namespace nsl::eval
