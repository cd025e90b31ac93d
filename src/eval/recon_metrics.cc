#include "nslslam/eval/recon_metrics.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include "nslslam/core/error.h"

// Exactness of the KD-tree relies on the distance and its lower bounds being rounded the same way;
// the eval target is compiled with -ffp-contract=off so no multiply-add gets fused differently.

namespace nsl::eval {
namespace {

constexpr int kLeafSize = 8;

inline double Sq3(double dx, double dy, double dz) { return dx * dx + dy * dy + dz * dz; }

// Uniform double in [0, 1) from the top 53 bits of one draw.
double Uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);  // 2^-53
}

// Checks the mesh and returns the cumulative face areas.
std::vector<double> CumulativeAreas(const TriangleMesh& mesh) {
  const size_t nv = mesh.vertices.size();
  for (size_t i = 0; i < nv; ++i) {
    Require(mesh.vertices[i].allFinite(), "mesh vertex ", i, " is not finite");
  }
  std::vector<double> cum(mesh.faces.size());
  double total = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    for (int c = 0; c < 3; ++c) {
      Require(face[static_cast<size_t>(c)] >= 0 &&
                  static_cast<size_t>(face[static_cast<size_t>(c)]) < nv,
              "mesh face ", f, " has vertex index ", face[static_cast<size_t>(c)], " outside [0, ",
              nv, ")");
    }
    const Vec3 a = mesh.vertices[static_cast<size_t>(face[0])].cast<double>();
    const Vec3 b = mesh.vertices[static_cast<size_t>(face[1])].cast<double>();
    const Vec3 c = mesh.vertices[static_cast<size_t>(face[2])].cast<double>();
    total += 0.5 * (b - a).cross(c - a).norm();
    cum[f] = total;
  }
  return cum;
}

std::vector<Vec3> SampleWithAreas(const TriangleMesh& mesh, const std::vector<double>& cum,
                                  int num_samples, uint64_t seed) {
  const double total = cum.back();
  // The last face with positive area (a draw that rounds up to `total` lands there).
  size_t last = cum.size() - 1;
  while (last > 0 && cum[last] == cum[last - 1]) --last;
  std::mt19937_64 rng(seed);
  std::vector<Vec3> out;
  out.reserve(static_cast<size_t>(num_samples));
  for (int s = 0; s < num_samples; ++s) {
    const double target = Uniform01(rng) * total;
    size_t f = static_cast<size_t>(std::upper_bound(cum.begin(), cum.end(), target) - cum.begin());
    if (f >= cum.size()) f = last;
    const double r1 = std::sqrt(Uniform01(rng));
    const double r2 = Uniform01(rng);
    const auto& face = mesh.faces[f];
    const Vec3 a = mesh.vertices[static_cast<size_t>(face[0])].cast<double>();
    const Vec3 b = mesh.vertices[static_cast<size_t>(face[1])].cast<double>();
    const Vec3 c = mesh.vertices[static_cast<size_t>(face[2])].cast<double>();
    out.push_back((1.0 - r1) * a + (r1 * (1.0 - r2)) * b + (r1 * r2) * c);
  }
  return out;
}

void CheckPoints(const std::vector<Vec3>& points, const char* name) {
  for (size_t i = 0; i < points.size(); ++i) {
    Require(points[i].allFinite(), name, " point ", i, " is not finite");
  }
}

double MedianOf(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  return 0.5 * (upper + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
}

double MeanOf(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

double FractionBelow(const std::vector<double>& v, double threshold) {
  if (v.empty()) return 0.0;
  const auto n = std::count_if(v.begin(), v.end(), [&](double d) { return d < threshold; });
  return static_cast<double>(n) / static_cast<double>(v.size());
}

}  // namespace

double SquaredDistance(const Vec3& a, const Vec3& b) {
  return Sq3(a.x() - b.x(), a.y() - b.y(), a.z() - b.z());
}

// ---------------------------------------------------------------------------------------------

std::vector<Vec3> SampleMeshUniform(const TriangleMesh& mesh, int num_samples, uint64_t seed) {
  Require(num_samples >= 0, "mesh sampling: number of samples must be non-negative, got ",
          num_samples);
  const std::vector<double> cum = CumulativeAreas(mesh);
  Require(!cum.empty(), "mesh sampling: the mesh has no faces");
  Require(cum.back() > 0, "mesh sampling: the mesh has zero total area");
  return SampleWithAreas(mesh, cum, num_samples, seed);
}

// ---------------------------------------------------------------------------------------------

PointKdTree::PointKdTree(const std::vector<Vec3>& points) {
  Require(points.size() <= static_cast<size_t>(INT_MAX), "KD-tree: too many points (",
          points.size(), ")");
  CheckPoints(points, "KD-tree");
  points_ = points;
  ids_.resize(points.size());
  std::iota(ids_.begin(), ids_.end(), 0);
  if (!points_.empty()) {
    nodes_.reserve(2 * points_.size() / kLeafSize + 1);
    Build(0, static_cast<int>(points_.size()));
  }
  // Reorder the points so that leaves are contiguous.
  std::vector<Vec3> ordered(points_.size());
  for (size_t k = 0; k < ids_.size(); ++k) ordered[k] = points[static_cast<size_t>(ids_[k])];
  points_.swap(ordered);
}

int PointKdTree::Build(int begin, int end) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.push_back(Node{});
  nodes_[static_cast<size_t>(index)].begin = begin;
  nodes_[static_cast<size_t>(index)].end = end;

  // points_ still holds the original order here; ids_[begin, end) is this node's subset.
  Vec3 lo = points_[static_cast<size_t>(ids_[static_cast<size_t>(begin)])];
  Vec3 hi = lo;
  for (int k = begin; k < end; ++k) {
    const Vec3& p = points_[static_cast<size_t>(ids_[static_cast<size_t>(k)])];
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  for (int k = 0; k < 3; ++k) {
    nodes_[static_cast<size_t>(index)].lo[k] = lo[k];
    nodes_[static_cast<size_t>(index)].hi[k] = hi[k];
  }
  if (end - begin <= kLeafSize) return index;
  int axis = 0;
  const Vec3 extent = hi - lo;
  extent.maxCoeff(&axis);
  if (!(extent[axis] > 0)) return index;  // all points coincide: one leaf

  const int mid = begin + (end - begin) / 2;
  auto first = ids_.begin() + begin;
  std::nth_element(first, ids_.begin() + mid, ids_.begin() + end, [&](int x, int y) {
    return points_[static_cast<size_t>(x)][axis] < points_[static_cast<size_t>(y)][axis];
  });
  const double split = points_[static_cast<size_t>(ids_[static_cast<size_t>(mid)])][axis];
  // Left holds coordinates <= split, right >= split.
  const int left = Build(begin, mid);
  const int right = Build(mid, end);
  Node& node = nodes_[static_cast<size_t>(index)];
  node.left = left;
  node.right = right;
  node.axis = axis;
  node.split = split;
  return index;
}

void PointKdTree::Search(int node_index, const double q[3], Neighbor& best) const {
  const Node& node = nodes_[static_cast<size_t>(node_index)];
  // Squared distance from q to the node's tight bounding box. For every point p inside the box,
  // the computed |q_k - p_k| is at least the computed gap to the box (rounding is monotone), so
  // this is a lower bound of every computed point distance. Prune only when it is strictly
  // larger than the best, so that equally distant points are still visited (smallest index wins).
  double bound = 0;
  for (int k = 0; k < 3; ++k) {
    const double gap = std::max({node.lo[k] - q[k], q[k] - node.hi[k], 0.0});
    bound += gap * gap;
  }
  if (bound > best.squared_distance) return;
  if (node.left < 0) {
    for (int k = node.begin; k < node.end; ++k) {
      const Vec3& p = points_[static_cast<size_t>(k)];
      const double d = Sq3(q[0] - p.x(), q[1] - p.y(), q[2] - p.z());
      const int id = ids_[static_cast<size_t>(k)];
      if (d < best.squared_distance || (d == best.squared_distance && id < best.index)) {
        best.squared_distance = d;
        best.index = id;
      }
    }
    return;
  }
  const bool left_first = q[node.axis] < node.split;
  Search(left_first ? node.left : node.right, q, best);
  Search(left_first ? node.right : node.left, q, best);
}

PointKdTree::Neighbor PointKdTree::Nearest(const Vec3& query) const {
  Require(!points_.empty(), "KD-tree: nearest-neighbour query on an empty tree");
  Require(query.allFinite(), "KD-tree: query point is not finite");
  Neighbor best;
  best.squared_distance = std::numeric_limits<double>::infinity();
  const double q[3] = {query.x(), query.y(), query.z()};
  Search(0, q, best);
  return best;
}

std::vector<double> NearestDistances(const PointKdTree& tree, const std::vector<Vec3>& queries,
                                     ThreadPool& pool) {
  Require(!tree.empty(), "nearest distances: the reference point set is empty");
  CheckPoints(queries, "query");
  std::vector<double> out(queries.size());
  pool.ParallelFor(
      queries.size(),
      [&](size_t b, size_t e) {
        for (size_t i = b; i < e; ++i)
          out[i] = std::sqrt(tree.Nearest(queries[i]).squared_distance);
      },
      1024);
  return out;
}

// ---------------------------------------------------------------------------------------------

void ReconOptions::Validate() const {
  Require(std::isfinite(threshold) && threshold > 0, "threshold must be positive, got ", threshold);
  Require(mesh_samples >= 1, "mesh_samples must be at least 1, got ", mesh_samples);
  Require(seed >= 0, "seed must be non-negative, got ", seed);
}

ReconResult ComputeReconMetrics(const std::vector<Vec3>& est_points,
                                const std::vector<Vec3>& gt_points, const ReconOptions& options,
                                ThreadPool& pool) {
  options.Validate();
  Require(!gt_points.empty(), "reconstruction metrics: the ground truth has no points");
  Require(gt_points.size() <= static_cast<size_t>(INT_MAX) &&
              est_points.size() <= static_cast<size_t>(INT_MAX),
          "reconstruction metrics: too many points");
  CheckPoints(gt_points, "ground-truth");
  CheckPoints(est_points, "estimated");
  ReconResult r;
  r.threshold = options.threshold;
  r.gt_points = static_cast<int>(gt_points.size());
  r.est_points = static_cast<int>(est_points.size());
  if (est_points.empty()) return r;

  const PointKdTree gt_tree(gt_points);
  const PointKdTree est_tree(est_points);
  const std::vector<double> acc = NearestDistances(gt_tree, est_points, pool);
  const std::vector<double> comp = NearestDistances(est_tree, gt_points, pool);
  r.precision = FractionBelow(acc, options.threshold);
  r.recall = FractionBelow(comp, options.threshold);
  r.fscore =
      r.precision + r.recall > 0 ? 2.0 * r.precision * r.recall / (r.precision + r.recall) : 0.0;
  r.accuracy_mean = MeanOf(acc);
  r.accuracy_median = MedianOf(acc);
  r.completion_mean = MeanOf(comp);
  r.completion_median = MedianOf(comp);
  return r;
}

ReconResult ComputeReconMetrics(const std::vector<Vec3>& est_points, const TriangleMesh& gt_mesh,
                                const ReconOptions& options, ThreadPool& pool) {
  options.Validate();
  const std::vector<Vec3> gt =
      SampleMeshUniform(gt_mesh, options.mesh_samples, static_cast<uint64_t>(options.seed));
  return ComputeReconMetrics(est_points, gt, options, pool);
}

ReconResult ComputeReconMetrics(const TriangleMesh& est_mesh, const TriangleMesh& gt_mesh,
                                const ReconOptions& options, ThreadPool& pool) {
  options.Validate();
  const std::vector<Vec3> gt =
      SampleMeshUniform(gt_mesh, options.mesh_samples, static_cast<uint64_t>(options.seed));
  const std::vector<double> cum = CumulativeAreas(est_mesh);
  std::vector<Vec3> est;
  if (!cum.empty() && cum.back() > 0) {
    est = SampleWithAreas(est_mesh, cum, options.mesh_samples,
                          static_cast<uint64_t>(options.seed) + 1);
  }
  return ComputeReconMetrics(est, gt, options, pool);
}

std::vector<char> SeenByViews(const std::vector<Vec3>& samples, const PinholeCamera& cam,
                              size_t count, const std::function<DepthView(size_t)>& views,
                              const VisibilityOptions& o, ThreadPool& pool) {
  std::vector<char> seen(samples.size(), 0);
  for (size_t i = 0; i < count; ++i) {
    const DepthView view = views(i);
    if (view.depth.empty()) continue;
    Require(view.depth.SameSize(cam.width, cam.height), "visibility: view ", i, " depth is ",
            view.depth.width(), "x", view.depth.height(), ", the camera ", cam.width, "x",
            cam.height);
    const SE3 cam_from_world = view.world_from_cam.Inverse();
    pool.ParallelFor(samples.size(), [&](size_t b, size_t e) {
      for (size_t k = b; k < e; ++k) {
        if (seen[k]) continue;
        const Vec3 pc = cam_from_world * samples[k];
        if (pc.z() < o.min_depth) continue;
        const Vec2 uv = cam.Project(pc);
        const int u = static_cast<int>(std::lround(uv.x())),
                  v = static_cast<int>(std::lround(uv.y()));
        if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) continue;
        const float z = view.depth(u, v);
        if (z > 0 && std::abs(z - pc.z()) < std::max(o.tolerance, o.relative * pc.z())) seen[k] = 1;
      }
    });
  }
  return seen;
}

}  // namespace nsl::eval
