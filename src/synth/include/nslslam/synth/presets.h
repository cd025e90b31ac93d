#pragma once
// Eight procedural indoor scenes named after Replica's (room0..room2, office0..office4):
// closed rooms 3-8 m across with furniture (tables with thin legs, chairs, shelves, boxes,
// cylinders, spheres), textured walls/floor and objects, and at least one large untextured wall.
// Deterministic for a given (name, seed).

#include <cstdint>
#include <string>
#include <vector>

#include "nslslam/synth/scene.h"

namespace nsl::synth {

const std::vector<std::string>& PresetNames();
// Throws nsl::Error for an unknown name (listing the known ones).
Scene BuildPreset(const std::string& name, uint32_t seed);

}  // namespace nsl::synth
