#pragma once
// Projector dot patterns: procedural D435-like pseudo-random dots and Kinect-like speckle, or a
// PNG (e.g. ../shared/data/patterns/D435.png) fitted to the projector resolution.

#include <cstdint>
#include <string>

#include "nslslam/core/image.h"

namespace nsl::synth {

// D435-like: irregular dots (jittered grid, ~`spacing` px apart), Gaussian profile of `sigma` px,
// varying brightness, dark background.
ImageU8 GenerateDotPattern(int width, int height, uint32_t seed, double spacing = 4.0,
                           double sigma = 0.7);
// The fraction of GenerateDotPattern's lattice cells left without a dot.
constexpr double kDotGapFraction = 0.12;
// GenerateDotPattern with one dot per `spacing`^2 px on average (the spacing as one measures it
// on a pattern: the square root of the area per dot, gaps included), i.e. a lattice pitch of
// spacing * sqrt(1 - kDotGapFraction).
ImageU8 GenerateDotPatternWithSpacing(int width, int height, uint32_t seed, double spacing,
                                      double sigma);
// Kinect-like speckle: 3x3 cells each holding one bright pixel at a pseudo-random position,
// some cells empty, with a 3x3-periodic bright registration dot every 9th cell.
ImageU8 GenerateSpeckle(int width, int height, uint32_t seed);
// Fits a pattern to width x height without resampling (dots keep their shape): the centre is
// cropped when larger, tiled (mirrored) when smaller.
ImageU8 FitPattern(const ImageU8& pattern, int width, int height);
// "d435" | "kinect" | a PNG path. Throws nsl::Error for an unknown name or a bad file.
ImageU8 MakePattern(const std::string& name_or_file, int width, int height, uint32_t seed);

}  // namespace nsl::synth
