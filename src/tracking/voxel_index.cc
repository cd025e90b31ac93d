#include "nslslam/tracking/voxel_index.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "nslslam/core/error.h"
#include "nslslam/core/voxel_key.h"

namespace nsl::tracking {
namespace {

constexpr int kCellLimit = static_cast<int>(kVoxelKeyOffset);

inline uint64_t Mix(uint64_t k) {
  k ^= k >> 33;
  k *= 0xff51afd7ed558ccdULL;
  k ^= k >> 33;
  return k;
}

// (d2, index) lexicographic order.
inline bool Better(float d2, int id, const Neighbor& n) {
  return d2 < n.squared_distance || (d2 == n.squared_distance && id < n.index);
}

// Inserts (d2, id) into a sorted list of at most k entries; count is updated.
inline void InsertSorted(Neighbor* out, int& count, int k, float d2, int id) {
  if (count == k && !Better(d2, id, out[k - 1])) return;
  int i = count < k ? count++ : k - 1;
  while (i > 0 && Better(d2, id, out[i - 1])) {
    out[i] = out[i - 1];
    --i;
  }
  out[i] = Neighbor{id, d2};
}

// floor(v * inv) as an int without a libm call (the default x86-64 target has no SSE4.1 round):
// exact for |v * inv| < 2^31, and the index keeps coordinates far below that (kCellLimit); values
// beyond it saturate harmlessly before the range checks.
inline int CellOf(float v, float inv) {
  const float x = std::clamp(v * inv, -2e9f, 2e9f);
  const int t = static_cast<int>(x);
  return t - (static_cast<float>(t) > x);
}

}  // namespace

namespace {

// The same operation order as SquaredDistanceF (results are identical bit for bit).
inline float SquaredDistance(const Vec3f& q, float x, float y, float z) {
  const float dx = q.x() - x, dy = q.y() - y, dz = q.z() - z;
  return dx * dx + dy * dy + dz * dz;
}

}  // namespace

uint64_t VoxelHashIndex::Key(int x, int y, int z) { return PackVoxelKey(x, y, z); }

VoxelHashIndex::VoxelHashIndex(const std::vector<Vec3f>& points, double cell_size)
    : cell_(cell_size),
      inv_cell_(static_cast<float>(1.0 / cell_size)),
      cell_f_(static_cast<float>(cell_size)) {
  Require(std::isfinite(cell_size) && cell_size > 0, "voxel index: cell size must be positive");
  const size_t n = points.size();
  Require(n < static_cast<size_t>(std::numeric_limits<int>::max()), "voxel index: too many points");
  std::vector<uint64_t> keys(n);
  for (size_t i = 0; i < n; ++i) {
    const Vec3f& p = points[i];
    Require(p.allFinite(), "voxel index: point ", i, " is not finite");
    int c[3];
    for (int a = 0; a < 3; ++a) {
      c[a] = CellOf(p[a], inv_cell_);
      Require(std::abs(c[a]) < kCellLimit - 2, "voxel index: point ", i, " is out of range");
      if (i == 0 || c[a] < min_cell_[a]) min_cell_[a] = c[a];
      if (i == 0 || c[a] > max_cell_[a]) max_cell_[a] = c[a];
    }
    keys[i] = Key(c[0], c[1], c[2]);
  }
  // (key, index) pairs sorted: points of a cell are contiguous, in index order.
  std::vector<std::pair<uint64_t, int>> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = {keys[i], static_cast<int>(i)};
  std::sort(order.begin(), order.end());
  points_.resize(n);
  size_t cells = 0;
  for (size_t i = 0; i < n; ++i) {
    const Vec3f& p = points[static_cast<size_t>(order[i].second)];
    points_[i] = Point{p.x(), p.y(), p.z(), order[i].second};
    if (i == 0 || order[i].first != order[i - 1].first) ++cells;
  }
  size_t cap = 16;
  while (cap < 2 * cells) cap <<= 1;
  table_.assign(cap, Slot{});
  mask_ = cap - 1;
  for (size_t i = 0; i < n;) {
    const uint64_t key = order[i].first;
    size_t j = i;
    while (j < n && order[j].first == key) ++j;
    uint64_t h = Mix(key) & mask_;
    while (table_[h].key != kEmpty) h = (h + 1) & mask_;
    table_[h] = Slot{key, static_cast<int>(i), static_cast<int>(j)};
    i = j;
  }
}

inline const VoxelHashIndex::Slot* VoxelHashIndex::Find(uint64_t key) const {
  uint64_t h = Mix(key) & mask_;
  while (true) {
    const Slot& s = table_[h];
    if (s.key == key) return &s;
    if (s.key == kEmpty) return nullptr;
    h = (h + 1) & mask_;
  }
}

inline float VoxelHashIndex::AxisBound(int c, float q) const {
  const float lo = static_cast<float>(c) * cell_f_, hi = lo + cell_f_;
  float gap = std::max(lo - q, q - hi);
  // Points are binned by floor(p / cell) in float, so a point may lie a few ulps outside its
  // cell's exact box: shrink the gap by a generous margin.
  gap -= 1e-5f * (std::abs(q) + cell_f_) + 1e-7f;
  return gap > 0 ? gap * gap * 0.9999f : 0.0f;
}

Neighbor VoxelHashIndex::Nearest(const Vec3f& q, float max_distance) const {
  return Search(q, max_distance, Neighbor{});
}

Neighbor VoxelHashIndex::NearestFrom(const Vec3f& q, float max_distance,
                                     const Neighbor& seed) const {
  const bool valid = seed.index >= 0 && static_cast<size_t>(seed.index) < points_.size() &&
                     seed.squared_distance <= max_distance * max_distance;
  return Search(q, max_distance, valid ? seed : Neighbor{});
}

Neighbor VoxelHashIndex::Search(const Vec3f& q, float max_distance, Neighbor best) const {
  if (points_.empty() || !q.allFinite() || !(max_distance >= 0)) return Neighbor{};
  const float max_d2 = max_distance * max_distance;
  // A better point than the seed lies within the seed's distance: only that ball is searched.
  const float radius = best.index >= 0 ? std::sqrt(best.squared_distance) : max_distance;
  constexpr int kSpan = 8;  // per-axis cells with a precomputed bound; wider ranges compute it
  int lo[3], hi[3], own[3];
  float bound[3][kSpan];
  for (int a = 0; a < 3; ++a) {
    // Widened by a hair so that float rounding never drops a cell the ball touches.
    const float reach = radius * 1.0001f + 1e-6f;
    lo[a] = std::max(CellOf(q[a] - reach, inv_cell_), min_cell_[a]);
    hi[a] = std::min(CellOf(q[a] + reach, inv_cell_), max_cell_[a]);
    if (lo[a] > hi[a]) return best;  // only without a seed (a seed lies inside the range)
    own[a] = CellOf(q[a], inv_cell_);
    for (int c = lo[a]; c <= hi[a] && c - lo[a] < kSpan; ++c)
      bound[a][c - lo[a]] = AxisBound(c, q[a]);
  }
  auto axis = [&](int a, int c) {
    return c - lo[a] < kSpan ? bound[a][c - lo[a]] : AxisBound(c, q[a]);
  };
  // Cells whose bound exceeds this cannot hold a better point.
  float limit = std::min(max_d2, best.squared_distance);
  auto scan = [&](const Slot* s) {
    for (int i = s->begin; i < s->end; ++i) {
      const Point& p = points_[static_cast<size_t>(i)];
      const float d2 = SquaredDistance(q, p.x, p.y, p.z);
      if (d2 <= max_d2 && Better(d2, p.id, best)) best = Neighbor{p.id, d2};
    }
    limit = std::min(max_d2, best.squared_distance);
  };
  const bool own_in = own[0] >= lo[0] && own[0] <= hi[0] && own[1] >= lo[1] && own[1] <= hi[1] &&
                      own[2] >= lo[2] && own[2] <= hi[2];
  if (own_in) {
    if (const Slot* s = Find(Key(own[0], own[1], own[2]))) scan(s);
  }
  for (int x = lo[0]; x <= hi[0]; ++x) {
    const float bx = axis(0, x);
    if (bx > limit) continue;
    for (int y = lo[1]; y <= hi[1]; ++y) {
      const float bxy = bx + axis(1, y);
      if (bxy > limit) continue;
      for (int z = lo[2]; z <= hi[2]; ++z) {
        if (bxy + axis(2, z) > limit) continue;
        if (own_in && x == own[0] && y == own[1] && z == own[2]) continue;
        if (const Slot* s = Find(Key(x, y, z))) scan(s);
      }
    }
  }
  return best;
}

int VoxelHashIndex::KNearest(const Vec3f& q, int k, float max_distance, Neighbor* out) const {
  if (k <= 0 || points_.empty() || !q.allFinite() || !(max_distance >= 0)) return 0;
  const float max_d2 = max_distance * max_distance;
  int c[3];
  for (int a = 0; a < 3; ++a) c[a] = CellOf(q[a], inv_cell_);
  // Rings needed to cover every occupied cell (bounds the loop for an infinite max_distance).
  int max_ring = 0;
  for (int a = 0; a < 3; ++a)
    max_ring = std::max({max_ring, std::abs(c[a] - min_cell_[a]), std::abs(max_cell_[a] - c[a])});
  if (std::isfinite(max_distance))
    max_ring = std::min(max_ring, static_cast<int>(std::ceil(max_distance * inv_cell_)) + 1);
  // Per-axis bounds for cells within kPre of q's cell (farther ones are computed when needed).
  constexpr int kPre = 1;
  float pre[3][2 * kPre + 1];
  for (int a = 0; a < 3; ++a)
    for (int o = -kPre; o <= kPre; ++o) pre[a][o + kPre] = AxisBound(c[a] + o, q[a]);
  auto axis = [&](int a, int cell) {
    const int o = cell - c[a];
    return o >= -kPre && o <= kPre ? pre[a][o + kPre] : AxisBound(cell, q[a]);
  };
  int count = 0;
  for (int r = 0; r <= max_ring; ++r) {
    for (int x = c[0] - r; x <= c[0] + r; ++x) {
      if (x < min_cell_[0] || x > max_cell_[0]) continue;
      const float bx = axis(0, x);
      for (int y = c[1] - r; y <= c[1] + r; ++y) {
        if (y < min_cell_[1] || y > max_cell_[1]) continue;
        const float bxy = bx + axis(1, y);
        const bool edge_xy = std::abs(x - c[0]) == r || std::abs(y - c[1]) == r;
        for (int z = c[2] - r; z <= c[2] + r; z += (edge_xy || r == 0) ? 1 : 2 * r) {
          if (z < min_cell_[2] || z > max_cell_[2]) continue;
          if (r > 0) {
            const float bound = bxy + axis(2, z);
            if (bound > max_d2 || (count == k && bound > out[k - 1].squared_distance)) continue;
          }
          const Slot* s = Find(Key(x, y, z));
          if (!s) continue;
          for (int i = s->begin; i < s->end; ++i) {
            const Point& p = points_[static_cast<size_t>(i)];
            const float d2 = SquaredDistance(q, p.x, p.y, p.z);
            if (d2 <= max_d2) InsertSorted(out, count, k, d2, p.id);
          }
        }
      }
    }
    // Everything outside rings 0..r is farther than r cells from q (q lies inside cell c); use a
    // slightly smaller bound than r * cell so float rounding can never make this unsafe.
    const float safe = static_cast<float>(r * cell_) * 0.9999f;
    if (count == k && out[k - 1].squared_distance <= safe * safe) break;
  }
  return count;
}

void VoxelHashIndex::KNearestOfIndexed(size_t begin, size_t end, int k, bool exact, Neighbor* out,
                                       int* counts) const {
  end = std::min(end, points_.size());
  if (k <= 0 || begin >= end) return;
  const float inf = std::numeric_limits<float>::infinity();
  // Everything outside the 3x3x3 block around q's cell is farther than one cell from q; the same
  // conservative bound as KNearest's after its first ring.
  const float safe = NearRadius();
  const float safe2 = safe * safe;
  std::vector<float> cx, cy, cz, d2;
  std::vector<int> cid;
  for (size_t i = begin; i < end;) {
    const Point& p0 = points_[i];
    const int c[3] = {CellOf(p0.x, inv_cell_), CellOf(p0.y, inv_cell_), CellOf(p0.z, inv_cell_)};
    size_t j = i + 1;
    while (j < end && CellOf(points_[j].x, inv_cell_) == c[0] &&
           CellOf(points_[j].y, inv_cell_) == c[1] && CellOf(points_[j].z, inv_cell_) == c[2])
      ++j;
    // Candidates: the points of the occupied cells among the 27 around c, the own cell's first
    // (the nearest are mostly there, so the list's k-th distance drops early and fewer farther
    // candidates are inserted; the k nearest under the (distance, index) order do not depend on
    // the order of insertion).
    cx.clear();
    cy.clear();
    cz.clear();
    cid.clear();
    auto gather = [&](int b, int e) {
      for (int m = b; m < e; ++m) {
        const Point& p = points_[static_cast<size_t>(m)];
        cx.push_back(p.x);
        cy.push_back(p.y);
        cz.push_back(p.z);
        cid.push_back(p.id);
      }
    };
    const Slot* own = Find(Key(c[0], c[1], c[2]));  // holds p0
    gather(own->begin, own->end);
    for (int x = std::max(c[0] - 1, min_cell_[0]); x <= std::min(c[0] + 1, max_cell_[0]); ++x)
      for (int y = std::max(c[1] - 1, min_cell_[1]); y <= std::min(c[1] + 1, max_cell_[1]); ++y)
        for (int z = std::max(c[2] - 1, min_cell_[2]); z <= std::min(c[2] + 1, max_cell_[2]); ++z) {
          if (x == c[0] && y == c[1] && z == c[2]) continue;
          if (const Slot* s = Find(Key(x, y, z))) gather(s->begin, s->end);
        }
    const size_t nc = cid.size();
    d2.resize(nc);
    for (; i < j; ++i) {
      const Point& p = points_[i];
      const Vec3f q(p.x, p.y, p.z);
      Neighbor* o = out + static_cast<size_t>(p.id) * static_cast<size_t>(k);
      // The same operation order as SquaredDistance (identical distances).
      for (size_t m = 0; m < nc; ++m) {
        const float dx = p.x - cx[m], dy = p.y - cy[m], dz = p.z - cz[m];
        d2[m] = dx * dx + dy * dy + dz * dz;
      }
      // Only candidates within `safe` can be final here (with k of them the list is exact; with
      // fewer, KNearest takes over), so farther ones are never inserted.
      int count = 0;
      float worst = safe2;  // the k-th distance once the list is full
      for (size_t m = 0; m < nc; ++m) {
        if (d2[m] > worst) continue;
        InsertSorted(o, count, k, d2[m], cid[m]);
        if (count == k) worst = o[k - 1].squared_distance;
      }
      if (count < k && exact) count = KNearest(q, k, inf, o);
      counts[p.id] = count;
    }
  }
}

Neighbor BruteForceNearest(const std::vector<Vec3f>& points, const Vec3f& q, float max_distance) {
  Neighbor best;
  if (!q.allFinite() || !(max_distance >= 0)) return best;
  const float max_d2 = max_distance * max_distance;
  for (size_t i = 0; i < points.size(); ++i) {
    const float d2 = SquaredDistanceF(q, points[i]);
    if (d2 <= max_d2 && Better(d2, static_cast<int>(i), best))
      best = Neighbor{static_cast<int>(i), d2};
  }
  return best;
}

int BruteForceKNearest(const std::vector<Vec3f>& points, const Vec3f& q, int k, float max_distance,
                       Neighbor* out) {
  if (k <= 0 || !q.allFinite() || !(max_distance >= 0)) return 0;
  const float max_d2 = max_distance * max_distance;
  int count = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const float d2 = SquaredDistanceF(q, points[i]);
    if (d2 <= max_d2) InsertSorted(out, count, k, d2, static_cast<int>(i));
  }
  return count;
}

}  // namespace nsl::tracking
