#pragma once
// Image files (PNG for IR/pattern/depth, PNG or JPEG for colour), read through OpenCV.
// Every reader throws nsl::Error naming the file for a missing, truncated or undecodable file, a
// format other than PNG and JPEG, an unexpected bit depth or channel count, a size over
// kMaxPixels (refused before decoding) or other than the expected one (when given).
// Depth PNGs are 16-bit with `scale` units per metre; 0 means no depth.

#include <cstdint>
#include <string>

#include "nslslam/core/image.h"

namespace nsl::io {

// The largest image the readers accept (8192 x 4096; sensors here are 1280 x 720 at most).
inline constexpr uint64_t kMaxPixels = uint64_t{1} << 25;

// Expected size; {0, 0} accepts any size.
struct ImageSize {
  int width = 0;
  int height = 0;
  bool any() const { return width == 0 && height == 0; }
};

// 8-bit single channel. A colour file is rejected unless allow_colour (then converted to luma).
ImageU8 ReadGray8(const std::string& path, ImageSize expected = {}, bool allow_colour = false);
// 8-bit colour (a grayscale file is replicated into three channels).
ImageRgb8 ReadRgb8(const std::string& path, ImageSize expected = {});
// 16-bit single channel, raw values.
ImageU16 ReadGray16(const std::string& path, ImageSize expected = {});
// 16-bit depth PNG -> metres (value / scale). 0, and `missing` when not 0 (7-Scenes writes
// 65535), mean no depth.
DepthImage ReadDepthPng(const std::string& path, double scale, ImageSize expected = {},
                        uint16_t missing = 0);

void WriteGray8(const std::string& path, const ImageU8& image);
void WriteRgb8(const std::string& path, const ImageRgb8& image);
void WriteGray16(const std::string& path, const ImageU16& image);
// Metres -> round(z * scale). Non-finite, non-positive and unrepresentable (> 65535/scale)
// depths are written as 0 (no depth); the count of such pixels is returned.
size_t WriteDepthPng(const std::string& path, const DepthImage& depth, double scale);

// Depth quantisation used by WriteDepthPng, exposed so that callers can reproduce it.
uint16_t QuantizeDepth(float metres, double scale);

}  // namespace nsl::io
