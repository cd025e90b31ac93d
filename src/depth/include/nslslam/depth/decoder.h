#pragma once
// Structured-light depth decoders: rectified IR-left + a right image (IR-right in stereo mode, the
// known pattern as the projector's virtual rectified view in projector mode) -> disparity in
// IR-left pixels, confidence, metric depth z = fx * B / (d + cx_right - cx_left) in the IR-left
// frame (stereo_geometry.h), and that depth registered into the RGB camera. Invalid pixels are 0
// everywhere; nothing is guessed unless hole filling is asked for.

#include <memory>
#include <string>

#include "nslslam/core/image.h"
#include "nslslam/core/rig.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/neural_options.h"
#include "nslslam/depth/sgm.h"
#include "nslslam/depth/stereo_geometry.h"

namespace nsl::depth {

struct DepthOptions {
  std::string decoder = "sgm";
  SgmOptions sgm;
  NeuralOptions neural;
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("decoder", decoder, "depth decoder: sgm | neural");
  }
};

struct DecoderInput {
  const Rig* rig = nullptr;  // mode, cameras, extrinsics (rectified: pure +x translation)
  const ImageU8* ir_left = nullptr;
  const ImageU8* right = nullptr;  // IR-right (stereo) or the pattern (projector)
};

struct DecodeResult {
  ImageF32 disparity;    // IR-left pixels, 0 = invalid
  ImageF32 confidence;   // 0..1, 0 where invalid
  DepthImage depth;      // metres in the IR-left frame, 0 = invalid
  DepthImage depth_rgb;  // metres in the RGB camera (same image when RGB coincides with IR-left)
  double ms = 0;         // wall time of Decode
};

class DepthDecoder {
 public:
  virtual ~DepthDecoder() = default;
  virtual std::string name() const = 0;
  // Throws nsl::Error for input it cannot decode (no IR, sizes, unrectified rig).
  virtual DecodeResult Decode(const DecoderInput& input) = 0;
  // Decode into an existing result, reusing its buffers (no per-frame allocation).
  virtual void Decode(const DecoderInput& input, DecodeResult* result) = 0;
};

// The SGM decoder. The factory of every decoder, CreateDepthDecoder, is module depth_neural's
// (nslslam/depth_neural/factory.h), the one module that may see LibTorch.
std::unique_ptr<DepthDecoder> CreateSgmDecoder(const DepthOptions& options, ThreadPool& pool);

// Checks that the rig is a rectified IR pair (or IR + projector) the decoders understand (pure +x
// translation; equal fx, fy, cy and height; cx may differ) and returns fx * baseline and
// cx_right - cx_left. Throws nsl::Error naming the problem.
StereoGeometry RectifiedGeometry(const Rig& rig);

// Disparity (IR-left px) -> depth z = fx_b / (d + cx_offset); 0 stays 0, and so does every d
// with d + cx_offset <= 0 (or NaN).
void DisparityToDepth(const ImageF32& disparity, const StereoGeometry& geometry, DepthImage* depth);

// What every decoder checks first: a rig, a rectified geometry (RectifiedGeometry), both images,
// IR-left of the rig's size and the right image of IR-left's. Throws nsl::Error naming the
// problem; returns the geometry.
StereoGeometry CheckDecoderInput(const DecoderInput& input);

// Depth in IR-left -> depth in the RGB camera: the same image when the cameras coincide,
// otherwise a forward warp with a z-buffer (nearest pixel, no hole filling).
void RegisterDepthToRgb(const DepthImage& depth_ir, const Rig& rig, DepthImage* depth_rgb);

}  // namespace nsl::depth
