#include "nslslam/synth/pattern.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <vector>

#include "nslslam/core/error.h"
#include "nslslam/io/image_io.h"

namespace nsl::synth {

ImageU8 GenerateDotPattern(int width, int height, uint32_t seed, double spacing, double sigma) {
  Require(width > 0 && height > 0, "pattern size must be positive");
  Require(spacing >= 1.5 && sigma > 0.1, "pattern spacing must be >= 1.5 px and sigma > 0.1 px");
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<float> acc(static_cast<size_t>(width) * height, 0.0f);
  const int r = static_cast<int>(std::ceil(3 * sigma));
  for (double gy = 0; gy < height; gy += spacing) {
    for (double gx = 0; gx < width; gx += spacing) {
      if (u(rng) < kDotGapFraction) continue;  // some gaps, as in real projectors
      const double cx = gx + spacing * (u(rng) - 0.5) * 0.9;
      const double cy = gy + spacing * (u(rng) - 0.5) * 0.9;
      const double amp = 0.55 + 0.45 * u(rng);
      const double s = sigma * (0.8 + 0.4 * u(rng));
      const int x0 = static_cast<int>(std::floor(cx)), y0 = static_cast<int>(std::floor(cy));
      for (int y = y0 - r; y <= y0 + r + 1; ++y) {
        if (y < 0 || y >= height) continue;
        for (int x = x0 - r; x <= x0 + r + 1; ++x) {
          if (x < 0 || x >= width) continue;
          const double d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
          acc[static_cast<size_t>(y) * width + x] +=
              static_cast<float>(amp * std::exp(-0.5 * d2 / (s * s)));
        }
      }
    }
  }
  ImageU8 out(width, height);
  for (size_t i = 0; i < acc.size(); ++i) {
    out.data()[i] = static_cast<uint8_t>(std::lround(255.0 * std::min(1.0f, acc[i])));
  }
  return out;
}

ImageU8 GenerateDotPatternWithSpacing(int width, int height, uint32_t seed, double spacing,
                                      double sigma) {
  Require(std::isfinite(spacing) && spacing >= 2, "pattern spacing must be >= 2 px, got ", spacing);
  return GenerateDotPattern(width, height, seed, spacing * std::sqrt(1.0 - kDotGapFraction), sigma);
}

ImageU8 GenerateSpeckle(int width, int height, uint32_t seed) {
  Require(width > 0 && height > 0, "pattern size must be positive");
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pos(0, 2), coin(0, 99);
  ImageU8 out(width, height, 0);
  for (int cy = 0; cy < height; cy += 3) {
    for (int cx = 0; cx < width; cx += 3) {
      if (coin(rng) < 30) continue;
      const int x = cx + pos(rng), y = cy + pos(rng);
      if (x < width && y < height) out(x, y) = static_cast<uint8_t>(180 + coin(rng) * 3 / 4);
    }
  }
  // Registration dots: brighter 2x2 dots on a coarse lattice.
  for (int y = 4; y + 1 < height; y += 27)
    for (int x = 4; x + 1 < width; x += 27)
      for (int k = 0; k < 4; ++k) out(x + k % 2, y + k / 2) = 255;
  return out;
}

ImageU8 FitPattern(const ImageU8& p, int width, int height) {
  Require(!p.empty(), "pattern is empty");
  ImageU8 out(width, height);
  const int ox = (p.width() - width) / 2, oy = (p.height() - height) / 2;
  auto mirror = [](int v, int n) {
    const int period = 2 * n;
    v %= period;
    if (v < 0) v += period;
    return v < n ? v : period - 1 - v;
  };
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      out(x, y) = p(mirror(x + ox, p.width()), mirror(y + oy, p.height()));
  return out;
}

ImageU8 MakePattern(const std::string& name, int width, int height, uint32_t seed) {
  if (name == "d435") return GenerateDotPattern(width, height, seed);
  if (name == "kinect") return GenerateSpeckle(width, height, seed);
  std::error_code ec;
  Require(std::filesystem::is_regular_file(name, ec), "--pattern: '", name,
          "' is neither d435, kinect nor an existing PNG file");
  return FitPattern(io::ReadGray8(name, {}, /*allow_colour=*/true), width, height);
}

}  // namespace nsl::synth
