#pragma once
// A renderable scene: triangles with per-triangle materials (procedural solid textures evaluated
// at the 3D hit point, so no UVs are needed) or per-vertex colours (user meshes), plus what the
// trajectory planner needs to stay in free space. World frame: z up, floor at z = 0, metres.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "nslslam/core/image.h"
#include "nslslam/core/se3.h"

namespace nsl::synth {

using Vec3f = Eigen::Vector3f;

enum class TextureKind : uint8_t {
  kSolid,     // one colour: a large untextured plane
  kNoise,     // multi-octave value noise between two colours (plaster, fabric)
  kChecker,   // 3D checkerboard (tiles)
  kStripes,   // wood-like stripes along one axis with noise
  kBlotches,  // sharp-edged noise blobs (posters, patterned fabric): many corners for features
  kImage,     // an image texture sampled at per-vertex UVs (user meshes)
};

struct Material {
  TextureKind kind = TextureKind::kSolid;
  Vec3f color_a{0.7f, 0.7f, 0.7f};  // linear RGB in [0, 1]
  Vec3f color_b{0.3f, 0.3f, 0.3f};
  float scale = 0.1f;  // feature size (m)
  uint32_t seed = 0;
  int texture = -1;  // kImage: index into Scene::textures
};

// A memo of value-noise lattice cells for one thread (not thread-safe: one per task). Nearby
// points mostly fall in the same cells of every octave, so a render that keeps one skips most of
// the lattice hashing; the values are exactly those computed without it.
class NoiseCache {
 public:
  // The 8 lattice values of cell (x, y, z) for `seed`, corner (i, j, k) at [4 i + 2 j + k].
  const float* Cell(int32_t x, int32_t y, int32_t z, uint32_t seed) {
    Entry& e =
        entries_[(static_cast<uint32_t>(x) * 0x85EBCA77u + static_cast<uint32_t>(y) * 0xC2B2AE3Du +
                  static_cast<uint32_t>(z) * 0x27D4EB2Fu + seed * 0x9E3779B1u) >>
                 (32 - kLogEntries)];
    if (e.valid && e.x == x && e.y == y && e.z == z && e.seed == seed) return e.c;
    return Fill(&e, x, y, z, seed);
  }

 private:
  static constexpr int kLogEntries = 9;
  struct Entry {
    int32_t x = 0, y = 0, z = 0;
    uint32_t seed = 0;
    bool valid = false;
    float c[8] = {};
  };
  const float* Fill(Entry* e, int32_t x, int32_t y, int32_t z, uint32_t seed);
  std::array<Entry, 1u << kLogEntries> entries_;
};

// An axis-aligned obstacle the camera must keep away from.
using Box3 = Eigen::AlignedBox3d;

struct Scene {
  std::vector<Vec3f> vertices;
  std::vector<std::array<int32_t, 3>> triangles;
  std::vector<int32_t>
      triangle_material;  // index into materials, per triangle (-1: vertex colours)
  std::vector<Material> materials;
  std::vector<Vec3f> vertex_colors;        // optional (user meshes), same size as vertices
  std::vector<Eigen::Vector2f> vertex_uv;  // optional (textured user meshes), same size
  std::vector<Image<Vec3f>> textures;      // linear RGB texture images
  // Procedural presets declare their free space exactly (room + obstacle boxes); for user meshes
  // the planner probes clearance by ray casting instead.
  bool boxes_describe_free_space = true;
  Box3 room;                       // the free-space bounds (inside the walls)
  std::vector<Box3> obstacles;     // furniture bounding boxes
  std::vector<Box3> large_planes;  // thin boxes around large untextured planes (for planning)
  // A furniture-free volume in front of large_planes.front() where the trajectory's plane
  // segment can see nothing but that plane and the floor (empty box: none, anywhere in front).
  Box3 plane_bay;

  int AddMaterial(const Material& m);
  // Appends a triangle (counter-clockwise seen from the side its normal faces).
  void AddTriangle(const Vec3f& a, const Vec3f& b, const Vec3f& c, int material);
  // Quad a-b-c-d (counter-clockwise from the visible side), split into `nu` x `nv` cells.
  void AddQuad(const Vec3f& a, const Vec3f& b, const Vec3f& c, const Vec3f& d, int material,
               int nu = 1, int nv = 1);
  // Closed box with outward faces; obstacle = register its bounds for planning.
  void AddBox(const Vec3f& min, const Vec3f& max, int material, bool obstacle = true);
  // Vertical cylinder (axis z) from z0 to z1, with caps.
  void AddCylinder(const Vec3f& base_center, float radius, float height, int material,
                   int segments = 24, bool obstacle = true);
  void AddSphere(const Vec3f& center, float radius, int material, int rings = 12, int segments = 24,
                 bool obstacle = true);

  // Albedo (linear RGB) of triangle `tri` at world point p with barycentrics (u, v).
  Vec3f Albedo(int tri, const Vec3f& p, float u, float v, NoiseCache* cache = nullptr) const;
  Vec3f TriangleNormal(int tri) const;
  size_t num_triangles() const { return triangles.size(); }
  // Throws nsl::Error if indices are out of range or arrays disagree in size.
  void Validate() const;
};

// Procedural texture value at p (deterministic); `cache` only saves time.
Vec3f EvaluateTexture(const Material& m, const Vec3f& p, NoiseCache* cache = nullptr);
// Smooth value noise in [0, 1] (hash-based, deterministic); `cache` only saves time.
float ValueNoise3(const Vec3f& p, uint32_t seed, NoiseCache* cache = nullptr);

}  // namespace nsl::synth
