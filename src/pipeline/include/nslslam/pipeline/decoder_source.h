#pragma once
// Depth decoders as pipeline depth sources: "sgm" (and "neural" once it exists) decode each
// frame's IR images (IR-left + IR-right, or IR-left + the sequence's pattern) into depth
// registered to the RGB camera.

#include "nslslam/depth/decoder.h"
#include "nslslam/pipeline/depth_source.h"

namespace nsl::pipeline {

// Registers "sgm" into the registry, decoding with `options` (copied).
void RegisterDecoderSources(DepthSourceRegistry* registry, const depth::DepthOptions& options);

}  // namespace nsl::pipeline
