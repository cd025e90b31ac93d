#pragma once
// User meshes for `nslslam synth --mesh FILE`: PLY (per-vertex colour) and Wavefront OBJ
// (per-vertex colour extension "v x y z r g b", or materials with Kd colours and map_Kd image
// textures at UVs). The free space for the trajectory planner is probed by ray casting.

#include <string>

#include "nslslam/synth/scene.h"

namespace nsl::synth {

// Throws nsl::Error naming the file (and line, for OBJ) on malformed input.
Scene LoadMeshScene(const std::string& path);
Scene LoadObj(const std::string& path);

}  // namespace nsl::synth
