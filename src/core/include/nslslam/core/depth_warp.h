#pragma once
// Moving a depth map from one camera into another (registration): both the decoders (decoded
// depth, IR-left -> RGB) and the sequence readers (a sensor's depth recorded in IR-left) use it,
// so that every depth map of a sequence reaches the RGB camera by the same rule.

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl {

// Forward warp of `depth` (metres, camera `from`, 0 = none) into camera `to`: each valid pixel is
// back-projected, moved by to_from_from, projected and written to the nearest pixel of `to`; where
// several land on one pixel the nearest surface wins (a z-buffer). Pixels nothing lands on stay 0
// (no hole filling). `out` is resized to `to`'s size. Throws nsl::Error when `depth` is not of
// `from`'s size.
void WarpDepth(const DepthImage& depth, const PinholeCamera& from, const SE3& to_from_from,
               const PinholeCamera& to, DepthImage* out);

}  // namespace nsl
