#include "nslslam/tracking/cloud.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"

namespace nsl::tracking {
namespace {

// Blocks for deterministic parallel work (results never depend on the thread count).
template <typename Fn>
void ForBlocks(ThreadPool* pool, size_t n, size_t block, const Fn& fn) {
  const size_t blocks = (n + block - 1) / block;
  auto run = [&](size_t b0, size_t b1) {
    for (size_t b = b0; b < b1; ++b) fn(b * block, std::min(n, (b + 1) * block));
  };
  if (pool && blocks > 1)
    pool->ParallelFor(blocks, run);
  else
    run(0, blocks);
}

}  // namespace

void CloudOptions::Validate() const {
  Require(pixel_stride >= 0 && pixel_stride <= 64, "pixel_stride must be in [0, 64]");
  Require(std::isfinite(voxel_size) && voxel_size >= 0 && voxel_size <= 1.0,
          "voxel_size must be in [0, 1] m");
  Require(max_points >= 10, "max_points must be at least 10");
  Require(neighbors >= 4 && neighbors <= 64, "neighbors must be in [4, 64]");
  Require(eigen_floor > 0 && eigen_floor <= 1, "eigen_floor must be in (0, 1]");
  Require(min_depth >= 0 && max_depth > min_depth, "max_depth must exceed min_depth");
}

Mat3f NormalizeCovariance(const Mat3f& raw, float eigen_floor, Mat3f* rotation, Vec3f* sigmas) {
  Eigen::SelfAdjointEigenSolver<Mat3f> es;
  es.computeDirect(raw);
  Mat3f U = es.eigenvectors();
  if (U.determinant() < 0) U.col(0) = -U.col(0);
  const Vec3f l = es.eigenvalues().cwiseMax(0.0f);
  if (rotation) *rotation = U;
  if (sigmas) *sigmas = l.cwiseSqrt();
  return ClampedCovariance(U, l, eigen_floor);
}

void EstimateCovariances(PreparedCloud& c, int k, float eigen_floor, double neighbor_cell,
                         const Vec3f& viewpoint, ThreadPool* pool) {
  const size_t n = c.points.size();
  c.covariances.assign(n, Mat3f::Identity());
  c.normals.assign(n, Vec3f::UnitZ());
  c.scales.assign(n, Vec3f::Zero());
  c.rotations.assign(n, Eigen::Quaternionf::Identity());
  if (n == 0) return;
  const VoxelHashIndex index(c.points, neighbor_cell);
  // Exact k nearest neighbours of every point (as index.KNearest per point), batched by cell.
  const size_t ku = static_cast<size_t>(k);
  std::vector<Neighbor> neighbors(n * ku);
  std::vector<int> counts(n, 0);
  ForBlocks(pool, n, 256, [&](size_t b, size_t e) {
    index.KNearestOfIndexed(b, e, k, neighbors.data(), counts.data());
  });
  ForBlocks(pool, n, 256, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      const Neighbor* nb = &neighbors[i * ku];
      const int m = counts[i];
      Vec3f mean = Vec3f::Zero();
      for (int j = 0; j < m; ++j) mean += c.points[static_cast<size_t>(nb[j].index)];
      mean /= static_cast<float>(std::max(m, 1));
      Mat3f C = Mat3f::Zero();
      for (int j = 0; j < m; ++j) {
        const Vec3f d = c.points[static_cast<size_t>(nb[j].index)] - mean;
        C += d * d.transpose();
      }
      C /= static_cast<float>(std::max(m, 1));
      Mat3f U;
      Vec3f s;
      if (m < 3) {
        c.covariances[i] = Mat3f::Identity();
        continue;
      }
      c.covariances[i] = NormalizeCovariance(C, eigen_floor, &U, &s);
      Vec3f normal = U.col(0);
      if (normal.dot(viewpoint - c.points[i]) < 0) normal = -normal;
      c.normals[i] = normal;
      c.scales[i] = s;
      c.rotations[i] = Eigen::Quaternionf(U).normalized();
    }
  });
}

PreparedCloud PrepareDepthCloud(const DepthImage& depth, const ImageRgb8* rgb,
                                const PinholeCamera& cam, const CloudOptions& o, ThreadPool* pool) {
  Require(depth.SameSize(cam.width, cam.height), "tracking: depth is ", depth.width(), "x",
          depth.height(), ", camera is ", cam.width, "x", cam.height);
  Require(rgb == nullptr || rgb->SameSize(depth), "tracking: colour and depth sizes differ");
  const int stride = o.pixel_stride > 0 ? o.pixel_stride : std::max(1, cam.width / 212);
  const float zmin = static_cast<float>(o.min_depth), zmax = static_cast<float>(o.max_depth);
  PreparedCloud c;
  const bool voxel = o.voxel_size > 0;
  // Open-addressing voxel table: key -> accumulator slot (the key is kept in the accumulator, so
  // that the table is one int per entry to clear).
  struct Acc {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d color = Eigen::Vector3d::Zero();
    int count = 0;
    uint64_t key = 0;
  };
  std::vector<Acc> acc;
  const size_t max_samples = static_cast<size_t>((cam.width + stride - 1) / stride) *
                             static_cast<size_t>((cam.height + stride - 1) / stride);
  size_t cap = 16;
  int cap_bits = 4;
  while (cap < 2 * max_samples) {
    cap <<= 1;
    ++cap_bits;
  }
  std::vector<int> slot_of(voxel ? cap : 0, -1);
  acc.reserve(max_samples / 2);
  const double inv = voxel ? 1.0 / o.voxel_size : 0.0;
  const float fx = static_cast<float>(1.0 / cam.fx), fy = static_cast<float>(1.0 / cam.fy);
  for (int y = 0; y < cam.height; y += stride) {
    const float* row = depth.row(y);
    for (int x = 0; x < cam.width; x += stride) {
      const float z = row[x];
      if (!(z > zmin && z < zmax)) continue;  // also rejects NaN
      const Vec3f p((static_cast<float>(x) - static_cast<float>(cam.cx)) * fx * z,
                    (static_cast<float>(y) - static_cast<float>(cam.cy)) * fy * z, z);
      int s;
      if (voxel) {
        const uint64_t key = VoxelKeyOf(p, inv);
        // Fibonacci hashing: the top bits of the product depend on every bit of the key (the
        // bits just above the 20th ignored x, and rows of voxels collided).
        uint64_t h = (key * 0x9E3779B97F4A7C15ULL) >> (64 - cap_bits);
        while (slot_of[h] >= 0 && acc[static_cast<size_t>(slot_of[h])].key != key)
          h = (h + 1) & (cap - 1);
        if (slot_of[h] < 0) {
          slot_of[h] = static_cast<int>(acc.size());
          acc.emplace_back().key = key;
        }
        s = slot_of[h];
      } else {
        s = static_cast<int>(acc.size());
        acc.emplace_back();
      }
      Acc& a = acc[static_cast<size_t>(s)];
      a.sum += p.cast<double>();
      if (rgb) {
        const Rgb8& px = (*rgb)(x, y);
        a.color += Eigen::Vector3d(px.r, px.g, px.b);
      }
      ++a.count;
    }
  }
  const size_t n = acc.size();
  const size_t step =
      n > static_cast<size_t>(o.max_points)
          ? (n + static_cast<size_t>(o.max_points) - 1) / static_cast<size_t>(o.max_points)
          : 1;
  c.points.reserve(n / step + 1);
  if (rgb) c.colors.reserve(n / step + 1);
  for (size_t i = 0; i < n; i += step) {
    c.points.push_back((acc[i].sum / acc[i].count).cast<float>());
    if (rgb) c.colors.push_back((acc[i].color / (255.0 * acc[i].count)).cast<float>());
  }
  // Neighbour cell: 2.5x the sample spacing, so that k = 10 usually resolves within the 27 cells
  // around a point (exact either way; 2.5 needed the fewest instructions on the benchmark clouds,
  // 2.0 and 3.0 about 8% more, falling back to ring searches or scanning more candidates).
  double spacing = o.voxel_size;
  if (!voxel) {
    // Pixel spacing at the median depth.
    std::vector<float> zs;
    for (size_t i = 0; i < c.points.size(); i += 16) zs.push_back(c.points[i].z());
    float zmed = 1.0f;
    if (!zs.empty()) {
      std::nth_element(zs.begin(), zs.begin() + static_cast<long>(zs.size() / 2), zs.end());
      zmed = zs[zs.size() / 2];
    }
    spacing = stride * zmed / cam.fx;
  }
  spacing *= static_cast<double>(step == 1 ? 1 : std::sqrt(static_cast<double>(step)));
  EstimateCovariances(c, o.neighbors, static_cast<float>(o.eigen_floor),
                      std::max(2.5 * spacing, 1e-3), Vec3f::Zero(), pool);
  return c;
}

void SetDepthNoiseWeights(const GicpOptions& o, PreparedCloud& c) {
  c.weights.clear();
  if (o.depth_noise == DepthNoise::kNone || c.size() == 0) return;
  auto sigma = [&](double z) {
    return o.noise_sigma0 + o.noise_k * (z - o.noise_z0) * (z - o.noise_z0);
  };
  double mean_z = 0;
  for (const Vec3f& p : c.points) mean_z += p.z();
  mean_z /= static_cast<double>(c.size());
  const double ref = sigma(mean_z);
  c.weights.resize(c.size());
  for (size_t i = 0; i < c.size(); ++i) {
    const double s = sigma(c.points[i].z());
    c.weights[i] = static_cast<float>(ref * ref / (s * s));
  }
}

PreparedCloud TransformCloud(const PreparedCloud& c, const SE3& T) {
  PreparedCloud out = c;
  const Mat3f R = T.Rotation().cast<float>();
  const Vec3f t = T.Translation().cast<float>();
  const Eigen::Quaternionf q = T.Quaternion().cast<float>();
  for (size_t i = 0; i < c.size(); ++i) {
    out.points[i] = R * c.points[i] + t;
    if (i < c.covariances.size()) out.covariances[i] = R * c.covariances[i] * R.transpose();
    if (i < c.normals.size()) out.normals[i] = R * c.normals[i];
    if (i < c.rotations.size()) out.rotations[i] = (q * c.rotations[i]).normalized();
  }
  return out;
}

PreparedCloud SelectPoints(const PreparedCloud& c, const std::vector<size_t>& indices) {
  auto pick = [&](const auto& from, auto& to) {
    if (from.empty()) return;
    Require(from.size() == c.size(), "SelectPoints: a per-point array of ", from.size(),
            " entries for ", c.size(), " points");
    to.reserve(indices.size());
    for (size_t i : indices) to.push_back(from[i]);
  };
  for (size_t i : indices) Require(i < c.size(), "SelectPoints: index ", i, " of ", c.size());
  PreparedCloud out;
  pick(c.points, out.points);
  pick(c.covariances, out.covariances);
  pick(c.normals, out.normals);
  pick(c.colors, out.colors);
  pick(c.scales, out.scales);
  pick(c.rotations, out.rotations);
  pick(c.weights, out.weights);
  return out;
}

void AppendAsGaussian(const PreparedCloud& c, size_t i, bool with_normals, GaussianSet* out) {
  out->means.push_back(c.points[i]);
  out->covariances.push_back(c.covariances[i]);
  if (with_normals) out->normals.push_back(c.normals[i]);
  out->colors.push_back(i < c.colors.size() ? c.colors[i] : Vec3f::Constant(0.5f));
  out->scales.push_back(c.scales[i]);
  out->rotations.push_back(c.rotations[i]);
  out->opacities.push_back(0.9f);
}

}  // namespace nsl::tracking
