#pragma once
// Nearest-neighbour search for tracking: a voxel hash over a static point set (points sorted by
// cell, open-addressing table from cell to its points). Queries are exact: they return the same
// neighbours as the brute-force references below, bit for bit (squared distances are computed by
// SquaredDistanceF in both; ties go to the smaller index).
// - Nearest(q, r): the nearest point within distance r, visiting only the cells that the ball
//   touches (at most 8 when r <= cell size, which is how tracking sizes its indices).
// - KNearest(q, k, r): the k nearest within r, by rings of cells around q until the k-th
//   distance is provably final.

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

namespace nsl::tracking {

using Vec3f = Eigen::Vector3f;

struct Neighbor {
  int index = -1;  // into the points given to the index; -1 = none
  float squared_distance = std::numeric_limits<float>::infinity();
};

// dx*dx + dy*dy + dz*dz, left to right. Inline: callers must compile without FMA contraction
// (nsl_tracking and test_tracking do, -ffp-contract=off) to get the index's exact distances.
inline float SquaredDistanceF(const Vec3f& a, const Vec3f& b) {
  const float dx = a.x() - b.x(), dy = a.y() - b.y(), dz = a.z() - b.z();
  return dx * dx + dy * dy + dz * dz;
}

// Cells are visited nearest first and skipped when their box lies provably farther than the best
// distance found so far (a conservative float bound), so exactness is kept while most cells of a
// coarse query are never looked up.

class VoxelHashIndex {
 public:
  VoxelHashIndex() = default;
  // Throws nsl::Error for a non-positive cell size, a non-finite point (naming it) or coordinates
  // beyond +-2^20 cells.
  VoxelHashIndex(const std::vector<Vec3f>& points, double cell_size);

  size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  double cell_size() const { return cell_; }

  // The nearest point with distance <= max_distance (index -1 when none).
  Neighbor Nearest(const Vec3f& q, float max_distance) const;
  // The same as Nearest(q, max_distance), given one indexed point already known to be within
  // max_distance: `seed` holds its index and its squared distance from q (as SquaredDistanceF
  // computes it). Only the cells within the seed's distance are visited, so a close seed (last
  // iteration's correspondence) makes the search cheap. An invalid seed (index < 0 or farther
  // than max_distance) is ignored.
  Neighbor NearestFrom(const Vec3f& q, float max_distance, const Neighbor& seed) const;
  // Up to k nearest points with distance <= max_distance, ascending (ties: smaller index first),
  // written to out[0..return). `out` must hold k entries. max_distance may be infinite.
  int KNearest(const Vec3f& q, int k, float max_distance, Neighbor* out) const;
  // The k nearest indexed points of indexed points themselves (self included), exactly as
  // KNearest(points[id], k, infinity): for the points at positions [begin, end) of the index's
  // cell order (0 <= begin <= end <= size(); blocks of it may run in parallel), writes
  // out[id * k ..] and counts[id] for each one's constructor index id. Points of one cell share
  // one gathered candidate list (the 27 cells around it), so the hash is probed once per cell
  // instead of once per cell and query; a point whose k-th neighbour is not provably inside that
  // block falls back to KNearest.
  void KNearestOfIndexed(size_t begin, size_t end, int k, Neighbor* out, int* counts) const {
    KNearestOfIndexed(begin, end, k, true, out, counts);
  }
  // The same, restricted to neighbours within NearRadius() (as KNearest(points[id], k,
  // NearRadius())): no ring-search fallback, so a point with fewer than k that close gets fewer.
  void KNearestOfIndexedNear(size_t begin, size_t end, int k, Neighbor* out, int* counts) const {
    KNearestOfIndexed(begin, end, k, false, out, counts);
  }
  // A little under one cell: every point outside the 27 cells around a point's own is farther.
  float NearRadius() const { return static_cast<float>(cell_) * 0.9999f; }

 private:
  struct Slot {
    uint64_t key = kEmpty;
    int begin = 0, end = 0;
  };
  struct Point {
    float x, y, z;
    int id;  // index into the points given to the constructor
  };
  static constexpr uint64_t kEmpty = std::numeric_limits<uint64_t>::max();
  static uint64_t Key(int x, int y, int z);
  const Slot* Find(uint64_t key) const;
  void KNearestOfIndexed(size_t begin, size_t end, int k, bool exact, Neighbor* out,
                         int* counts) const;
  // Nearest within max_distance, starting from `best` (none, or a valid seed).
  Neighbor Search(const Vec3f& q, float max_distance, Neighbor best) const;
  // Lower bound on the squared distance along one axis from coordinate q to any point of cell
  // c; the sum over the axes bounds the squared distance to the cell's points.
  float AxisBound(int c, float q) const;

  double cell_ = 1.0;
  float inv_cell_ = 1.0f, cell_f_ = 1.0f;
  std::vector<Point> points_;  // sorted by cell
  std::vector<Slot> table_;    // power-of-two size
  uint64_t mask_ = 0;
  int min_cell_[3] = {0, 0, 0}, max_cell_[3] = {0, 0, 0};  // occupied cell bounds
};

// Brute-force references (O(n) per query), same contracts as the index.
Neighbor BruteForceNearest(const std::vector<Vec3f>& points, const Vec3f& q, float max_distance);
int BruteForceKNearest(const std::vector<Vec3f>& points, const Vec3f& q, int k, float max_distance,
                       Neighbor* out);

}  // namespace nsl::tracking
