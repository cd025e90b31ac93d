#include "nslslam/synth/srgb.h"

#include <algorithm>
#include <cmath>

namespace nsl::synth {
namespace {
float FromBits(uint32_t bits) {
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}
}  // namespace

uint8_t LinearToSrgb8(float linear) {
  const float c = std::clamp(linear, 0.0f, 1.0f);
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<uint8_t>(std::lround(255.0f * s));
}

Srgb8Encoder::Srgb8Encoder() {
  constexpr uint32_t kOne = 0x3F800000u;  // the bits of 1.0f; [0, 1) are the bits below it
  first_[0] = 0.0f;
  for (int k = 1; k < 256; ++k) {
    uint32_t lo = 0, hi = kOne;  // LinearToSrgb8(lo) < k <= LinearToSrgb8(hi)
    while (hi - lo > 1) {
      const uint32_t mid = lo + (hi - lo) / 2;
      (LinearToSrgb8(FromBits(mid)) >= k ? hi : lo) = mid;
    }
    first_[k] = FromBits(hi);
  }
  start_.resize(kOne >> kBucketShift);
  for (size_t b = 0; b < start_.size(); ++b)
    start_[b] = LinearToSrgb8(FromBits(static_cast<uint32_t>(b) << kBucketShift));
}

}  // namespace nsl::synth
