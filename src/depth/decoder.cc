#include "nslslam/depth/decoder.h"

#include <chrono>
#include <cmath>
#include <limits>

#include "nslslam/core/depth_warp.h"
#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"

namespace nsl::depth {

void DepthOptions::Validate() const {
  Require(decoder == "sgm" || decoder == "neural", "decoder must be sgm or neural, got '", decoder,
          "'");
  WithPrefix("sgm", [&] { sgm.Validate(); });
  WithPrefix("neural", [&] { neural.Validate(); });
}

void NeuralOptions::Validate() const {
  Require(std::isfinite(scale) && scale >= 0 && scale <= 1,
          "scale must be in (0, 1] or 0 (as trained), got ", scale);
  Require(iterations >= 0 && iterations <= 64, "iterations must be in [0, 64], got ", iterations);
  Require(std::isfinite(min_confidence) && min_confidence >= 0 && min_confidence < 1,
          "min_confidence must be in [0, 1), got ", min_confidence);
  Require(std::isfinite(min_depth) && min_depth > 0, "min_depth must be positive, got ", min_depth);
  Require(std::isfinite(max_depth) && max_depth > min_depth,
          "max_depth must be larger than min_depth, got ", max_depth);
  Require(std::isfinite(edge_step) && edge_step >= 0, "edge_step must be >= 0, got ", edge_step);
  Require(threads >= 0 && threads <= 256, "threads must be in [0, 256], got ", threads);
}

StereoGeometry RectifiedGeometry(const Rig& rig) {
  Require(rig.has_ir(),
          "depth: the sequence has no IR cameras (mode none); a decoder needs IR-left",
          " and IR-right or a projector pattern");
  const SE3& t = rig.left_from_right;
  const Vec3 tr = t.Translation();
  const double b = rig.baseline();
  Require(b > 0, "depth: the rig baseline is zero");
  const double rot = (t.Rotation() - Mat3::Identity()).norm();
  Require(rot < 1e-6 && std::abs(tr.y()) < 1e-6 * b + 1e-9 && std::abs(tr.z()) < 1e-6 * b + 1e-9 &&
              tr.x() > 0,
          "depth: the rig is not rectified (ir_left_from_",
          rig.mode == SlMode::kStereo ? "ir_right" : "projector",
          " must be a pure +x translation); rectify the images first");
  const PinholeCamera& l = rig.ir_left;
  const PinholeCamera& r = rig.right;
  Require(std::abs(l.fx - r.fx) < 1e-6 * l.fx && std::abs(l.fy - r.fy) < 1e-6 * l.fy &&
              std::abs(l.cy - r.cy) < 1e-6 && l.height == r.height,
          "depth: IR-left and the ", rig.mode == SlMode::kStereo ? "IR-right camera" : "projector",
          " must share fx, fy, cy and height (rectified)");
  // cx may differ (a rectification that keeps both images' full field of view shifts one
  // principal point): the offset enters z = fx * B / (d + cx_right - cx_left).
  StereoGeometry g;
  g.fx_b = l.fx * b;
  g.cx_offset = r.cx - l.cx;
  return g;
}

void DisparityToDepth(const ImageF32& disparity, const StereoGeometry& geometry,
                      DepthImage* depth) {
  if (!depth->SameSize(disparity)) depth->Reset(disparity.width(), disparity.height(), 0.0f);
  const float f = static_cast<float>(geometry.fx_b);
  const float offset = static_cast<float>(geometry.cx_offset);
  const float* d = disparity.data();
  float* z = depth->data();
  for (size_t i = 0; i < disparity.size(); ++i) {
    // 0 is the invalid marker even where the offset would make it a valid disparity.
    const float s = d[i] + offset;
    z[i] = d[i] != 0.0f && s > 0.0f ? f / s : 0.0f;
  }
}

void RegisterDepthToRgb(const DepthImage& depth_ir, const Rig& rig, DepthImage* depth_rgb) {
  const SE3& T = rig.rgb_from_ir_left;
  const bool same_pose =
      (T.Rotation() - Mat3::Identity()).norm() < 1e-9 && T.Translation().norm() < 1e-9;
  if (same_pose && rig.rgb == rig.ir_left) {
    *depth_rgb = depth_ir;
    return;
  }
  WarpDepth(depth_ir, rig.ir_left, T, rig.rgb, depth_rgb);
}

StereoGeometry CheckDecoderInput(const DecoderInput& input) {
  Require(input.rig != nullptr, "depth: decoder input has no rig");
  const Rig& rig = *input.rig;
  const StereoGeometry geometry = RectifiedGeometry(rig);
  const char* right_name = rig.mode == SlMode::kStereo ? "IR-right image" : "projector pattern";
  Require(input.ir_left != nullptr && !input.ir_left->empty(),
          "depth: decoder input has no IR-left image");
  Require(input.right != nullptr && !input.right->empty(), "depth: decoder input has no ",
          right_name);
  const ImageU8& left = *input.ir_left;
  const ImageU8& right = *input.right;
  Require(left.width() == rig.ir_left.width && left.height() == rig.ir_left.height,
          "depth: IR-left image is ", left.width(), "x", left.height(), ", the rig says ",
          rig.ir_left.width, "x", rig.ir_left.height);
  Require(right.SameSize(left), "depth: the ", right_name, " is ", right.width(), "x",
          right.height(), ", IR-left is ", left.width(), "x", left.height(),
          " (the decoder needs one rectified size)");
  return geometry;
}

namespace {

class SgmDecoder : public DepthDecoder {
 public:
  SgmDecoder(const DepthOptions& options, ThreadPool& pool) : matcher_(options.sgm, pool) {}
  std::string name() const override { return "sgm"; }

  DecodeResult Decode(const DecoderInput& input) override {
    DecodeResult r;
    Decode(input, &r);
    return r;
  }

  void Decode(const DecoderInput& input, DecodeResult* result) override {
    const Stopwatch total;
    const StereoGeometry geometry = CheckDecoderInput(input);
    const ImageU8& left = *input.ir_left;
    const ImageU8& right = *input.right;
    const Rig& rig = *input.rig;
    const DisparityRange range = RangeFor(geometry, left.width());
    matcher_.Match(left, right, range, &sgm_);
    log::Debug("sgm: ", range.count, " disparities from ", range.min, ", census ", sgm_.ms_census,
               " ms, aggregation ", sgm_.ms_aggregate, " ms, post ", sgm_.ms_post, " ms");
    result->disparity = sgm_.disparity;
    result->confidence = sgm_.confidence;
    DisparityToDepth(sgm_.disparity, geometry, &result->depth);
    RegisterDepthToRgb(result->depth, rig, &result->depth_rgb);
    result->ms = total.Ms();
  }

 private:
  // The range of the last geometry and width: a sequence keeps one rig, so its warnings (range
  // clipped, far depths out of reach) are logged once, not on every frame.
  const DisparityRange& RangeFor(const StereoGeometry& g, int width) {
    if (!has_range_ || g.fx_b != range_geometry_.fx_b || g.cx_offset != range_geometry_.cx_offset ||
        width != range_width_) {
      const SgmOptions& o = matcher_.options();
      // The depth range is configured as depth.sgm.min_depth / max_depth: the prefix names them.
      try {
        range_ = DisparityRangeFor(g, o.min_depth, o.max_depth, width);
      } catch (const Error& e) {
        Fail("depth.sgm: ", e.what());
      }
      range_geometry_ = g;
      range_width_ = width;
      has_range_ = true;
    }
    return range_;
  }

  SgmMatcher matcher_;
  SgmResult sgm_;
  bool has_range_ = false;
  StereoGeometry range_geometry_;
  int range_width_ = 0;
  DisparityRange range_;
};

}  // namespace

std::unique_ptr<DepthDecoder> CreateSgmDecoder(const DepthOptions& options, ThreadPool& pool) {
  return std::make_unique<SgmDecoder>(options, pool);
}

}  // namespace nsl::depth
