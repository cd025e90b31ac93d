#pragma once
// Linear-light [0, 1] values to 8-bit sRGB.

#include <array>
#include <cstdint>
#include <cstring>
#include <vector>

namespace nsl::synth {

// round(255 * s(clamp(linear, 0, 1))) with s the sRGB transfer curve (12.92 c below 0.0031308,
// 1.055 c^(1/2.4) - 0.055 above).
uint8_t LinearToSrgb8(float linear);

// LinearToSrgb8 by table, without a pow per value: the same byte for every float (the curve is
// monotone, so each output level starts at one float, found by bisection on the float's bits;
// a value's bucket of 2^15 consecutive floats gives the level at its start, and the level is
// stepped up past the starts that are <= the value). Built once per use (microseconds).
class Srgb8Encoder {
 public:
  Srgb8Encoder();
  uint8_t operator()(float linear) const {
    if (!(linear > 0.0f)) return linear == linear ? 0 : LinearToSrgb8(linear);  // <= 0; NaN
    if (linear >= 1.0f) return 255;
    uint32_t bits;
    std::memcpy(&bits, &linear, sizeof bits);
    int v = start_[bits >> kBucketShift];
    while (v < 255 && linear >= first_[v + 1]) ++v;
    return static_cast<uint8_t>(v);
  }

 private:
  static constexpr int kBucketShift = 15;
  std::array<float, 256> first_{};  // first_[k]: the smallest float giving level k (k >= 1)
  std::vector<uint8_t> start_;      // the level at the first float of each bucket
};

}  // namespace nsl::synth
