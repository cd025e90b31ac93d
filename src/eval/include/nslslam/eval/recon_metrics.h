#pragma once
// Reconstruction metrics: precision / recall / F-score at a distance threshold, accuracy
// (estimate -> ground truth distances) and completion (ground truth -> estimate distances), with
// meshes turned into point sets by area-uniform sampling.
//
// A point counts as "within threshold" when its nearest-neighbour distance d satisfies
// d < threshold (strictly). Distances are Euclidean, in the units of the input (metres).

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/mesh.h"
#include "nslslam/core/se3.h"
#include "nslslam/core/thread_pool.h"

namespace nsl::eval {

// Draws num_samples points uniformly by area from the mesh's surface (faces of zero area are
// never drawn). Deterministic for a given seed on every platform (own mt19937_64-based draws,
// no std distributions). Throws nsl::Error for num_samples < 0, a face index outside
// [0, vertices.size()) (naming the face), a non-finite vertex, a mesh without faces or with zero
// total area.
std::vector<Vec3> SampleMeshUniform(const TriangleMesh& mesh, int num_samples, uint64_t seed);

// Squared Euclidean distance computed exactly as the KD-tree does: dx*dx + dy*dy + dz*dz with
// d = a - b, left to right, without fused multiply-adds (brute-force references should use it).
double SquaredDistance(const Vec3& a, const Vec3& b);

// A static 3-D KD-tree for exact nearest-neighbour queries. The reported squared distance is
// computed as dx*dx + dy*dy + dz*dz (in that order, d = query - point) and the pruning is
// conservative under floating-point rounding, so the result equals a brute-force scan bit for bit;
// among equally distant points the one with the smallest index wins.
class PointKdTree {
 public:
  struct Neighbor {
    int index = -1;  // into the points given to the constructor
    double squared_distance = 0;
  };

  // Throws nsl::Error for a non-finite point (naming its index) or more than INT_MAX points.
  explicit PointKdTree(const std::vector<Vec3>& points);

  size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  // Throws nsl::Error when the tree is empty or the query is not finite.
  Neighbor Nearest(const Vec3& query) const;

 private:
  struct Node {
    // Leaf: [begin, end) into points_/ids_, left = -1. Inner: split axis/value, children.
    int begin = 0, end = 0;
    int left = -1, right = -1;
    int axis = 0;
    double split = 0;
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};  // tight bounding box of the node's points
  };
  int Build(int begin, int end);
  void Search(int node, const double q[3], Neighbor& best) const;

  std::vector<Vec3> points_;  // reordered so that every leaf is contiguous
  std::vector<int> ids_;      // original index of points_[k]
  std::vector<Node> nodes_;
};

// Nearest-neighbour distance (not squared) from every query to the tree, computed in parallel on
// the pool. Throws nsl::Error when the tree is empty or a query is not finite.
std::vector<double> NearestDistances(const PointKdTree& tree, const std::vector<Vec3>& queries,
                                     ThreadPool& pool);

struct ReconOptions {
  double threshold = 0.05;
  int mesh_samples = 200000;
  int seed = 0;

  // Throws nsl::Error naming the field, e.g. "threshold must be positive".
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("threshold", threshold, "distance (m) under which a point counts as matched");
    v("mesh_samples", mesh_samples, "points sampled uniformly by area from each mesh");
    v("seed", seed, "random seed for mesh sampling (the estimated mesh uses seed + 1)");
  }
};

struct ReconResult {
  double precision = 0;  // fraction of estimated points within threshold of the ground truth
  double recall = 0;     // fraction of ground-truth points within threshold of the estimate
  double fscore = 0;     // 2PR / (P + R), 0 when both are 0
  // Statistics of the nearest-neighbour distances (metres). With no estimated points they are
  // undefined and reported as 0 (est_points == 0 tells).
  double accuracy_mean = 0, accuracy_median = 0;      // estimate -> ground truth
  double completion_mean = 0, completion_median = 0;  // ground truth -> estimate
  double threshold = 0;
  int est_points = 0;
  int gt_points = 0;

  // Whether there was an estimate to measure (est_points > 0). Without one precision, recall and
  // fscore are 0 and the accuracy and completion statistics are undefined (reported as 0).
  bool measured() const { return est_points > 0; }
};

// Compares point sets. An empty estimate gives precision = recall = fscore = 0; an empty ground
// truth, a non-finite point or invalid options throw nsl::Error. options.mesh_samples is unused.
ReconResult ComputeReconMetrics(const std::vector<Vec3>& est_points,
                                const std::vector<Vec3>& gt_points, const ReconOptions& options,
                                ThreadPool& pool);
// Estimated points against a ground-truth mesh (sampled with options.mesh_samples, options.seed).
ReconResult ComputeReconMetrics(const std::vector<Vec3>& est_points, const TriangleMesh& gt_mesh,
                                const ReconOptions& options, ThreadPool& pool);
// Both meshes sampled (the estimate with seed + 1). An estimated mesh without faces or with zero
// total area counts as an empty estimate (it is still checked for bad indices and vertices).
ReconResult ComputeReconMetrics(const TriangleMesh& est_mesh, const TriangleMesh& gt_mesh,
                                const ReconOptions& options, ThreadPool& pool);

// The observed part of a scene, as evaluations cull a ground-truth mesh to what the cameras saw:
// a surface sample is seen by a view when it lies in front of the camera (z > min_depth), projects
// into its image, and agrees with that view's depth there within max(tolerance, relative x z),
// i.e. nothing occludes it. The tolerance absorbs the depth images' quantisation and the
// samples' distance to the pixel centre.
struct VisibilityOptions {
  double min_depth = 0.1;   // m
  double tolerance = 0.03;  // m
  double relative = 0.02;   // of the depth
};
struct DepthView {
  SE3 world_from_cam;
  DepthImage depth;  // metres, in `camera`
};
// Marks (1) the samples any of the views sees. `views` yields view k of `count`.
std::vector<char> SeenByViews(const std::vector<Vec3>& samples, const PinholeCamera& camera,
                              size_t count, const std::function<DepthView(size_t)>& views,
                              const VisibilityOptions& options, ThreadPool& pool);

}  // namespace nsl::eval
