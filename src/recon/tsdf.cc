#include "nslslam/recon/tsdf.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <unordered_set>

#include "frame_checks.h"
#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"

namespace nsl::recon {
namespace {

using Cell = VoxelCell;

bool InKeyRange(const Cell& c) {
  const int64_t limit = kVoxelKeyOffset - 1;
  return std::abs(c.x()) < limit && std::abs(c.y()) < limit && std::abs(c.z()) < limit;
}

uint64_t Key(const Cell& c) { return PackVoxelKey(c.x(), c.y(), c.z()); }

// The six tetrahedra of a cube around its diagonal from corner 0 to corner 7; corner i sits at
// offset (i & 1, (i >> 1) & 1, (i >> 2) & 1).
constexpr std::array<std::array<int, 4>, 6> kTetrahedra = {{
    {0, 1, 3, 7},
    {0, 1, 5, 7},
    {0, 2, 3, 7},
    {0, 2, 6, 7},
    {0, 4, 5, 7},
    {0, 4, 6, 7},
}};

struct EdgeHash {
  size_t operator()(const std::pair<uint64_t, uint64_t>& e) const {
    return std::hash<uint64_t>()(e.first * 0x9E3779B97F4A7C15ULL ^ e.second);
  }
};

}  // namespace

void TsdfOptions::Validate() const {
  Require(std::isfinite(voxel_size) && voxel_size >= 1e-3, "mesh_voxel_size must be >= 0.001 m");
  Require(std::isfinite(truncation) && truncation >= 2 * voxel_size,
          "mesh_truncation must be at least two voxels (", 2 * voxel_size, " m)");
  Require(min_depth >= 0 && max_depth > min_depth, "mesh max_depth must exceed min_depth");
  Require(stride >= 1 && stride <= 64, "mesh_stride must be in [1, 64]");
}

TsdfVolume::TsdfVolume(const TsdfOptions& options) : options_(options) { options_.Validate(); }

void TsdfVolume::Integrate(const DepthImage& depth, const ImageRgb8* rgb, const PinholeCamera& cam,
                           const SE3& world_from_cam) {
  RequireFrameInput("mesh", depth, rgb, cam, world_from_cam);
  const double v = options_.voxel_size, trunc = options_.truncation;
  colored_ = colored_ || rgb != nullptr;
  // Allocate: the voxels within the band along the strided pixels' rays.
  std::unordered_set<uint64_t> touched;
  std::vector<Cell> cells;
  const Vec3 centre = world_from_cam.Translation();
  for (int y = 0; y < cam.height; y += options_.stride) {
    for (int x = 0; x < cam.width; x += options_.stride) {
      const float z = depth(x, y);
      if (!(z > options_.min_depth && z < options_.max_depth)) continue;
      const Vec3 p = world_from_cam * cam.Backproject(x, y, z);
      const Vec3 dir = (p - centre).normalized();
      for (double s = -trunc; s <= trunc; s += 0.5 * v) {
        const Vec3 q = (p + s * dir) / v;
        const Cell c(static_cast<int64_t>(std::floor(q.x())),
                     static_cast<int64_t>(std::floor(q.y())),
                     static_cast<int64_t>(std::floor(q.z())));
        if (!InKeyRange(c)) continue;
        if (touched.insert(Key(c)).second) cells.push_back(c);
      }
    }
  }
  // Update each touched voxel once, from the depth its centre projects to.
  const SE3 cam_from_world = world_from_cam.Inverse();
  for (const Cell& c : cells) {
    const Vec3 w = (c.cast<double>() + Vec3::Constant(0.5)) * v;
    const Vec3 pc = cam_from_world * w;
    if (pc.z() <= 1e-6) continue;
    const Vec2 px = cam.Project(pc);
    const int u = static_cast<int>(std::lround(px.x())), r = static_cast<int>(std::lround(px.y()));
    if (u < 0 || r < 0 || u >= cam.width || r >= cam.height) continue;
    const float z = depth(u, r);
    if (!(z > options_.min_depth && z < options_.max_depth)) continue;
    const double sdf = z - pc.z();
    if (sdf < -trunc) continue;  // far behind the surface: unobserved
    const float t = static_cast<float>(std::min(1.0, sdf / trunc));
    Voxel& vx = voxels_[Key(c)];
    const float w_new = vx.weight + 1;
    vx.tsdf = (vx.tsdf * vx.weight + t) / w_new;
    if (rgb) {
      const Rgb8& col = (*rgb)(u, r);
      vx.color = (vx.color * vx.weight + Eigen::Vector3f(col.r, col.g, col.b)) / w_new;
    }
    vx.weight = w_new;
  }
}

TriangleMesh TsdfVolume::ExtractMesh() const {
  TriangleMesh mesh;
  const double v = options_.voxel_size;
  std::unordered_map<std::pair<uint64_t, uint64_t>, int32_t, EdgeHash> edge_vertex;
  std::vector<Eigen::Vector3f> normal_sum;
  // Deterministic order: sort the cube origins.
  std::vector<std::pair<uint64_t, Cell>> origins;
  origins.reserve(voxels_.size());
  for (const auto& kv : voxels_) {
    origins.emplace_back(kv.first, UnpackVoxelKey(kv.first));
  }
  std::sort(origins.begin(), origins.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [key0, origin] : origins) {
    std::array<const Voxel*, 8> corner{};
    std::array<uint64_t, 8> keys{};
    std::array<Cell, 8> cells;
    bool complete = true;
    for (int i = 0; i < 8 && complete; ++i) {
      cells[i] = origin + Cell(i & 1, (i >> 1) & 1, (i >> 2) & 1);
      keys[i] = Key(cells[i]);
      const auto it = voxels_.find(keys[i]);
      complete = it != voxels_.end() && it->second.weight > 0 && std::abs(it->second.tsdf) < 1;
      if (complete) corner[i] = &it->second;
    }
    if (!complete) continue;
    const auto vertex = [&](int a, int b) {
      const std::pair<uint64_t, uint64_t> e = std::minmax(keys[a], keys[b]);
      const auto it = edge_vertex.find(e);
      if (it != edge_vertex.end()) return it->second;
      const float ta = corner[a]->tsdf, tb = corner[b]->tsdf;
      const float s = ta / (ta - tb);
      const Vec3 pa = (cells[a].cast<double>() + Vec3::Constant(0.5)) * v;
      const Vec3 pb = (cells[b].cast<double>() + Vec3::Constant(0.5)) * v;
      mesh.vertices.push_back((pa + s * (pb - pa)).cast<float>());
      const Eigen::Vector3f col = corner[a]->color + s * (corner[b]->color - corner[a]->color);
      mesh.colors.push_back({static_cast<uint8_t>(std::lround(std::clamp(col.x(), 0.f, 255.f))),
                             static_cast<uint8_t>(std::lround(std::clamp(col.y(), 0.f, 255.f))),
                             static_cast<uint8_t>(std::lround(std::clamp(col.z(), 0.f, 255.f)))});
      normal_sum.push_back(Eigen::Vector3f::Zero());
      const int32_t id = static_cast<int32_t>(mesh.vertices.size() - 1);
      edge_vertex.emplace(e, id);
      return id;
    };
    // The gradient of the cube (towards free space) orients its triangles.
    Eigen::Vector3f grad = Eigen::Vector3f::Zero();
    for (int i = 0; i < 8; ++i)
      grad += corner[i]->tsdf * Eigen::Vector3f((i & 1) ? 1.f : -1.f, ((i >> 1) & 1) ? 1.f : -1.f,
                                                ((i >> 2) & 1) ? 1.f : -1.f);
    const auto triangle = [&](int32_t a, int32_t b, int32_t c) {
      if (a == b || b == c || a == c) return;
      const Eigen::Vector3f n =
          (mesh.vertices[b] - mesh.vertices[a]).cross(mesh.vertices[c] - mesh.vertices[a]);
      if (n.dot(grad) < 0) std::swap(b, c);
      mesh.faces.push_back({a, b, c});
      const Eigen::Vector3f nn = n.dot(grad) < 0 ? -n : n;
      for (int32_t id : {a, b, c}) normal_sum[static_cast<size_t>(id)] += nn;
    };
    for (const auto& tet : kTetrahedra) {
      std::array<int, 4> in{}, out{};
      int n_in = 0, n_out = 0;
      for (int c : tet) (corner[c]->tsdf < 0 ? in[n_in++] : out[n_out++]) = c;
      if (n_in == 0 || n_out == 0) continue;
      if (n_in == 1 || n_out == 1) {
        const int lone = n_in == 1 ? in[0] : out[0];
        const std::array<int, 4>& rest = n_in == 1 ? out : in;
        triangle(vertex(lone, rest[0]), vertex(lone, rest[1]), vertex(lone, rest[2]));
      } else {  // two and two: a quad
        const int32_t a = vertex(in[0], out[0]), b = vertex(in[0], out[1]);
        const int32_t c = vertex(in[1], out[1]), d = vertex(in[1], out[0]);
        triangle(a, b, c);
        triangle(a, c, d);
      }
    }
  }
  if (!colored_) mesh.colors.clear();
  mesh.normals.reserve(normal_sum.size());
  for (const Eigen::Vector3f& n : normal_sum)
    mesh.normals.push_back(n.norm() > 0 ? Eigen::Vector3f(n.normalized()) : n);
  return mesh;
}

}  // namespace nsl::recon
