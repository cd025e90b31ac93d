#pragma once
// The frames of report.html as base64 PNG (private to the module): grey IR images and
// colour-mapped depth and error maps, with the colour map's stops for the legend.

#include <string>
#include <string_view>
#include <vector>

#include "nslslam/core/image.h"

namespace nsl::report {

std::string Base64(std::string_view bytes);

enum class ColorMap { kTurbo, kViridis };

// "#rrggbb" at n evenly spaced positions of the map, for ColorBarSvg.
std::vector<std::string> ColorMapStops(ColorMap map, int n);

// PNG bytes of the image, scaled down (area average) to at most max_width.
std::string GrayPng(const ImageU8& image, int max_width);
// PNG bytes of `values` colour-mapped over [lo, hi] (clamped), scaled down (nearest: no value
// is blended with a missing one) to at most max_width; non-finite values are white (missing).
std::string ColorMappedPng(const ImageF32& values, double lo, double hi, ColorMap map,
                           int max_width);

// The q-quantile (0..1) of the finite values of the images together (at most ~200k of them,
// evenly strided); NaN when there is none.
double Quantile(const std::vector<const ImageF32*>& images, double q);

}  // namespace nsl::report
