#include "nslslam/tracking/gicp.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"

namespace nsl::tracking {
namespace {

constexpr size_t kBlock = 256;

template <typename Fn>
void ForBlocks(ThreadPool* pool, size_t n, const Fn& fn) {
  const size_t blocks = (n + kBlock - 1) / kBlock;
  auto run = [&](size_t b0, size_t b1) {
    for (size_t b = b0; b < b1; ++b) fn(b, b * kBlock, std::min(n, (b + 1) * kBlock));
  };
  if (pool && blocks > 1)
    pool->ParallelFor(blocks, run);
  else
    run(0, blocks);
}

// Normal equations of r^T M r with J = [-[q]x, I] (q = T p, M symmetric), accumulated without
// forming J: with v = M r and B = [q]x M,
//   H = [[B [q]x^T, B], [B^T, M]],  g = [q x v; v],  E += r . v.
// Only the upper triangle of H is summed (21 values); Finish() mirrors it.
struct Accumulator {
  double h[21] = {};  // row-major upper triangle of H
  double g[6] = {};
  double error = 0, sq_dist = 0;
  int count = 0;

  // m = {m00, m01, m02, m11, m12, m22}
  inline void Add(const double q[3], const double r[3], const double m[6]) {
    const double M[3][3] = {{m[0], m[1], m[2]}, {m[1], m[3], m[4]}, {m[2], m[4], m[5]}};
    double v[3];
    for (int i = 0; i < 3; ++i) v[i] = M[i][0] * r[0] + M[i][1] * r[1] + M[i][2] * r[2];
    // B = [q]x M, rows: [q]x = [[0, -qz, qy], [qz, 0, -qx], [-qy, qx, 0]].
    double B[3][3];
    for (int j = 0; j < 3; ++j) {
      B[0][j] = -q[2] * M[1][j] + q[1] * M[2][j];
      B[1][j] = q[2] * M[0][j] - q[0] * M[2][j];
      B[2][j] = -q[1] * M[0][j] + q[0] * M[1][j];
    }
    // H_ww = B [q]x^T: entry (i, j) = B_i . S_j with S the rows of [q]x.
    const double hww00 = -B[0][1] * q[2] + B[0][2] * q[1];
    const double hww01 = B[0][0] * q[2] - B[0][2] * q[0];
    const double hww02 = -B[0][0] * q[1] + B[0][1] * q[0];
    const double hww11 = B[1][0] * q[2] - B[1][2] * q[0];
    const double hww12 = -B[1][0] * q[1] + B[1][1] * q[0];
    const double hww22 = -B[2][0] * q[1] + B[2][1] * q[0];
    // Row 0..2 (omega), columns 0..5; rows 3..5 (upsilon), columns 3..5.
    h[0] += hww00;
    h[1] += hww01;
    h[2] += hww02;
    h[3] += B[0][0];
    h[4] += B[0][1];
    h[5] += B[0][2];
    h[6] += hww11;
    h[7] += hww12;
    h[8] += B[1][0];
    h[9] += B[1][1];
    h[10] += B[1][2];
    h[11] += hww22;
    h[12] += B[2][0];
    h[13] += B[2][1];
    h[14] += B[2][2];
    h[15] += m[0];
    h[16] += m[1];
    h[17] += m[2];
    h[18] += m[3];
    h[19] += m[4];
    h[20] += m[5];
    g[0] += q[1] * v[2] - q[2] * v[1];
    g[1] += q[2] * v[0] - q[0] * v[2];
    g[2] += q[0] * v[1] - q[1] * v[0];
    g[3] += v[0];
    g[4] += v[1];
    g[5] += v[2];
    error += r[0] * v[0] + r[1] * v[1] + r[2] * v[2];
    sq_dist += r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    ++count;
  }
  void Merge(const Accumulator& o) {
    for (int i = 0; i < 21; ++i) h[i] += o.h[i];
    for (int i = 0; i < 6; ++i) g[i] += o.g[i];
    error += o.error;
    sq_dist += o.sq_dist;
    count += o.count;
  }
  LinearSystem Finish() const {
    LinearSystem s;
    for (int i = 0, k = 0; i < 6; ++i)
      for (int j = i; j < 6; ++j, ++k) s.H(i, j) = s.H(j, i) = h[k];
    for (int i = 0; i < 6; ++i) s.g(i) = g[i];
    s.error = error;
    s.count = count;
    return s;
  }
};

// Symmetric 3x3 inverse by cofactors: in = {a00, a01, a02, a11, a12, a22}, same layout out.
// Returns false when the determinant is not positive (the sum of two PSD covariances with a
// floored spectrum never is).
inline bool InverseSym3(const double a[6], double out[6]) {
  const double c00 = a[3] * a[5] - a[4] * a[4];
  const double c01 = a[2] * a[4] - a[1] * a[5];
  const double c02 = a[1] * a[4] - a[2] * a[3];
  const double det = a[0] * c00 + a[1] * c01 + a[2] * c02;
  if (!(det > 0)) return false;
  const double inv = 1.0 / det;
  out[0] = c00 * inv;
  out[1] = c01 * inv;
  out[2] = c02 * inv;
  out[3] = (a[0] * a[5] - a[2] * a[2]) * inv;
  out[4] = (a[1] * a[2] - a[0] * a[4]) * inv;
  out[5] = (a[0] * a[3] - a[1] * a[1]) * inv;
  return true;
}

// M = (C_t + R C_s R^T)^-1 in the symmetric layout; false when not invertible.
inline bool Weight(const Mat3f& ct, const Mat3f& cs, const double R[3][3], double m[6]) {
  // A = R C_s, then the upper triangle of A R^T, plus C_t.
  double A[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      A[i][j] = R[i][0] * cs(0, j) + R[i][1] * cs(1, j) + R[i][2] * cs(2, j);
  auto e = [&](int i, int j) {
    return A[i][0] * R[j][0] + A[i][1] * R[j][1] + A[i][2] * R[j][2] + ct(i, j);
  };
  const double c[6] = {e(0, 0), e(0, 1), e(0, 2), e(1, 1), e(1, 2), e(2, 2)};
  return InverseSym3(c, m);
}

struct Reduced {
  LinearSystem sys;
  double sq_dist = 0;  // sum |r|^2
};

// One pass over the source at pose T: nearest Gaussians within `gate`, normal equations, in
// fixed blocks summed in order (the result does not depend on the thread count).
// `hints` (one per source point, -1 = none) seed each search with the previous correspondence
// and receive the new one; the correspondences are exactly those without hints.
Reduced Reduce(const PreparedCloud& src, const PreparedTarget& target, const SE3& T, double gate,
               std::vector<int>& hints, ThreadPool* pool) {
  const GaussianSet& tgt = target.gaussians();
  const size_t n = src.size();
  const size_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<Accumulator> parts(blocks);
  const Mat3 Rm = T.Rotation();
  const Vec3 tv = T.Translation();
  double R[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R[i][j] = Rm(i, j);
  ForBlocks(pool, n, [&](size_t b, size_t begin, size_t end) {
    Accumulator acc;  // a local (not aliased by the loop's loads), stored at the end
    // A point without a correspondence of its own is seeded with the previous point's (source
    // points are in pixel order, so it is usually close); within a block only, so that the
    // searches do not depend on the thread count (their results never depend on the seed).
    int previous = -1;
    for (size_t i = begin; i < end; ++i) {
      const Vec3f& p = src.points[i];
      double q[3];
      for (int k = 0; k < 3; ++k)
        q[k] = R[k][0] * p.x() + R[k][1] * p.y() + R[k][2] * p.z() + tv(k);
      const Neighbor nb = target.Nearest(
          Vec3f(static_cast<float>(q[0]), static_cast<float>(q[1]), static_cast<float>(q[2])), gate,
          hints[i] >= 0 ? hints[i] : previous);
      if (nb.index < 0) continue;
      hints[i] = previous = nb.index;
      const size_t j = static_cast<size_t>(nb.index);
      double m[6];
      if (!Weight(tgt.covariances[j], src.covariances[i], R, m)) continue;
      if (!src.weights.empty())
        for (double& x : m) x *= src.weights[i];
      const Vec3f& mu = tgt.means[j];
      const double r[3] = {q[0] - mu.x(), q[1] - mu.y(), q[2] - mu.z()};
      acc.Add(q, r, m);
    }
    parts[b] = acc;
  });
  Accumulator total;
  for (const auto& p : parts) total.Merge(p);
  Reduced out;
  out.sys = total.Finish();
  out.sq_dist = total.sq_dist;
  return out;
}

}  // namespace

std::shared_ptr<const MapSnapshot> CloudSnapshot(const PreparedCloud& cloud) {
  auto snapshot = std::make_shared<MapSnapshot>();
  snapshot->version = 1;
  snapshot->gaussians.means = cloud.points;
  snapshot->gaussians.covariances = cloud.covariances;
  return snapshot;
}

void GicpOptions::Validate() const {
  Require(max_iterations >= 1 && max_iterations <= 1000, "max_iterations must be in [1, 1000]");
  Require(fine_gate > 0 && coarse_gate >= fine_gate && coarse_gate <= 5.0,
          "coarse_gate must be in [fine_gate, 5] and fine_gate positive");
  Require(levels >= 1 && levels <= 10, "levels must be in [1, 10]");
  Require(relocalize_gate >= coarse_gate && relocalize_gate <= 5.0,
          "relocalize_gate must be in [coarse_gate, 5] m");
  Require(rotation_eps > 0 && translation_eps > 0,
          "rotation_eps and translation_eps must be positive");
  Require(damping >= 0 && damping < 1, "damping must be in [0, 1)");
  Require(degeneracy_ratio >= 0 && degeneracy_ratio < 1, "degeneracy_ratio must be in [0, 1)");
  Require(std::isfinite(motion_prior_ratio) && motion_prior_ratio >= 0 && motion_prior_ratio < 1,
          "motion_prior_ratio must be in [0, 1)");
  Require(motion_prior_ratio == 0 || degeneracy_ratio > 0,
          "motion_prior_ratio needs degeneracy_ratio > 0 (the scaled eigen-step)");
  Require(min_correspondences >= 6, "min_correspondences must be at least 6");
  Require(std::isfinite(noise_sigma0) && noise_sigma0 > 0, "noise_sigma0 must be positive");
  Require(std::isfinite(noise_k) && noise_k >= 0, "noise_k must be non-negative");
  Require(std::isfinite(noise_z0) && noise_z0 >= 0 && noise_z0 < 10,
          "noise_z0 must be in [0, 10) m");
}

std::vector<double> GicpOptions::Gates(bool relocalize) const {
  std::vector<double> g;
  if (relocalize && relocalize_gate > coarse_gate) g.push_back(relocalize_gate);
  for (int l = 0; l < levels; ++l) {
    const double s = levels == 1 ? 1.0 : static_cast<double>(l) / (levels - 1);
    g.push_back(levels == 1 ? fine_gate : coarse_gate * std::pow(fine_gate / coarse_gate, s));
  }
  return g;
}

PreparedTarget::PreparedTarget(std::shared_ptr<const MapSnapshot> snapshot,
                               const std::vector<double>& gates, ThreadPool* pool)
    : snapshot_(std::move(snapshot)), gates_(gates) {
  Require(snapshot_ != nullptr, "tracking: null map snapshot");
  for (double g : gates_) indices_.emplace_back(snapshot_->gaussians.means, g);
  for (size_t i = 0; i < gates_.size(); ++i) ascending_.push_back(i);
  std::stable_sort(ascending_.begin(), ascending_.end(),
                   [&](size_t a, size_t b) { return gates_[a] < gates_[b]; });
  const size_t n = snapshot_->gaussians.means.size();
  if (indices_.empty() || n == 0) return;
  // The k nearest of every mean, self included, among those within the near radius (no ring
  // searches: farther ones only loosen the bound below) of the second finest index (2x the fine
  // gate by default): at map densities (the tracker's target is deduplicated on a 3 cm grid) the
  // finest one's 27 cells often hold fewer than k, a coarser one's far more candidates.
  constexpr size_t kl = kLocalNeighbors;
  const int k = kLocalNeighbors + 1;
  std::vector<Neighbor> knn(n * (kl + 1));
  std::vector<int> counts(n, 0);
  const VoxelHashIndex& lists = indices_[ascending_[std::min<size_t>(1, ascending_.size() - 1)]];
  ForBlocks(pool, n, [&](size_t, size_t b, size_t e) {
    lists.KNearestOfIndexedNear(b, e, k, knn.data(), counts.data());
  });
  local_.resize(n * kl);
  local_r2_.resize(n);
  for (size_t j = 0; j < n; ++j) {
    const Neighbor* nb = &knn[j * (kl + 1)];
    const int m = counts[j];
    int* out = &local_[j * kl];
    size_t w = 0;
    for (int i = 0; i < m && w < kl; ++i)
      if (static_cast<size_t>(nb[i].index) != j) out[w++] = nb[i].index;
    for (; w < kl; ++w) out[w] = static_cast<int>(j);
    // Every unlisted mean is at least as far from mu_j as the k-th found (sorted, and the list
    // holds the k - 1 nearest others, or all but a duplicate of j) or, with fewer found, as the
    // near radius (all the means that close are listed): |q - mu_j| below half that distance
    // makes them all farther from q than mu_j (triangle inequality). The factor leaves room for
    // the float rounding of both squared distances.
    const float near = lists.NearRadius();
    const float bound = m < k ? near * near : nb[m - 1].squared_distance;
    local_r2_[j] = bound * (0.25f * (1.0f - 1e-4f));
  }
}

Neighbor PreparedTarget::Nearest(const Vec3f& q, double gate, int hint) const {
  bool known = false;
  for (double g : gates_) known |= g == gate;
  if (!known) Fail("tracking: no target index for gate ", gate);
  const std::vector<Vec3f>& means = snapshot_->gaussians.means;
  if (!q.allFinite()) return Neighbor{};  // as the searches answer
  if (hint >= 0 && static_cast<size_t>(hint) < means.size()) {
    // Walk from the hint to the best of its list while that improves: a Gaussian j with
    // |q - mu_j|^2 < local_r2_[j] certifies that the nearest is j or one of its listed neighbours
    // (the search's own answer: same distances, same tie-break), and otherwise the walk at least
    // hands the search a closer seed.
    Neighbor best{hint, SquaredDistanceF(q, means[static_cast<size_t>(hint)])};
    for (int step = 0; step < kWalkSteps; ++step) {
      const size_t h = static_cast<size_t>(best.index);
      const bool certain = best.squared_distance < local_r2_[h];
      // The best of best and the list under the (distance, index) order: the smallest distance
      // first (branch-free), then the smallest index holding it.
      const int* list = &local_[h * kLocalNeighbors];
      float d[kLocalNeighbors];
      for (int m = 0; m < kLocalNeighbors; ++m)
        d[m] = SquaredDistanceF(q, means[static_cast<size_t>(list[m])]);
      float dmin = best.squared_distance;
      for (int m = 0; m < kLocalNeighbors; ++m) dmin = std::min(dmin, d[m]);
      Neighbor next{dmin == best.squared_distance ? best.index : std::numeric_limits<int>::max(),
                    dmin};
      for (int m = 0; m < kLocalNeighbors; ++m)
        if (d[m] == dmin && list[m] < next.index) next.index = list[m];
      if (certain) {
        const float gf = static_cast<float>(gate);
        return next.squared_distance <= gf * gf ? next : Neighbor{};
      }
      if (next.index == best.index) break;  // a local minimum of the walk, not certified
      best = next;
    }
    // The nearest within the finest gate that holds the seed is the nearest within `gate` too.
    for (size_t i : ascending_) {
      if (gates_[i] > gate) break;
      const float g = static_cast<float>(gates_[i]);
      if (best.squared_distance <= g * g) return indices_[i].NearestFrom(q, g, best);
    }
  }
  for (size_t i : ascending_) {
    if (gates_[i] > gate) break;
    const Neighbor nb = indices_[i].Nearest(q, static_cast<float>(gates_[i]));
    if (nb.index >= 0 || gates_[i] == gate) return nb;
  }
  return Neighbor{};
}

const VoxelHashIndex& PreparedTarget::IndexFor(double gate) const {
  for (size_t i = 0; i < gates_.size(); ++i)
    if (gates_[i] == gate) return indices_[i];
  Fail("tracking: no target index for gate ", gate);
}

Vec3 GicpResidual(const SE3& T, const Vec3& p, const Vec3& mu, Mat36* jacobian) {
  const Vec3 q = T * p;
  if (jacobian) *jacobian = T.ActionJacobian(p);
  return q - mu;
}

LinearSystem LinearizeGeo(const PreparedCloud& source, const GaussianSet& target,
                          const std::vector<Correspondence>& pairs, const SE3& T,
                          const SE3& weights_at) {
  Accumulator acc;
  const Mat3 Rw = weights_at.Rotation();
  double R[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R[i][j] = Rw(i, j);
  for (const auto& c : pairs) {
    const size_t i = static_cast<size_t>(c.source), j = static_cast<size_t>(c.target);
    double m[6];
    if (!Weight(target.covariances[j], source.covariances[i], R, m)) continue;
    if (!source.weights.empty())
      for (double& x : m) x *= source.weights[i];
    const Vec3 q = T * source.points[i].cast<double>();
    const Vec3 r = q - target.means[j].cast<double>();
    acc.Add(q.data(), r.data(), m);
  }
  return acc.Finish();
}

SE3 AnchorExposure::ExposureAt(const SE3& world_from_cam) const {
  return world_from_cam * SE3::Exp(gain * (world_from_reference.Inverse() * world_from_cam).Log());
}

LinearSystem LinearizeAnchors(const std::vector<Anchor>& anchors, const SE3& T,
                              const AnchorExposure* exposure) {
  Accumulator acc;
  const SE3 X = exposure ? exposure->ExposureAt(T) * exposure->rgb_from_depth : T;
  const Mat3 R = X.Rotation();
  const Vec3 t = X.Translation();
  for (const auto& a : anchors) {
    const Vec3 q = R * a.a + t;
    const Vec3 r = q - a.b;
    const Mat3 W = a.has_info ? Mat3(a.c * a.info) : Mat3(a.c * Mat3::Identity());
    const double m[6] = {W(0, 0), W(0, 1), W(0, 2), W(1, 1), W(1, 2), W(2, 2)};
    acc.Add(q.data(), r.data(), m);
  }
  LinearSystem s = acc.Finish();
  if (exposure) {
    const double k = exposure->JacobianScale();
    s.H *= k * k;
    s.g *= k;
  }
  return s;
}

double AdaptiveAlpha(const Mat6& H_geo, const Mat6& H_anc, double lo, double hi) {
  const double ta = H_anc.trace();
  if (!(ta > 0)) return lo;
  return std::clamp(H_geo.trace() / ta, lo, hi);
}

std::vector<Correspondence> FindCorrespondences(const PreparedCloud& source,
                                                const PreparedTarget& target, const SE3& T,
                                                double gate, ThreadPool* pool) {
  target.IndexFor(gate);  // throws for a gate the target was not prepared for
  std::vector<int> match(source.size(), -1);
  ForBlocks(pool, source.size(), [&](size_t, size_t b, size_t e) {
    for (size_t i = b; i < e; ++i)
      match[i] = target.Nearest((T * source.points[i].cast<double>()).cast<float>(), gate).index;
  });
  std::vector<Correspondence> out;
  for (size_t i = 0; i < match.size(); ++i)
    if (match[i] >= 0) out.push_back(Correspondence{static_cast<int>(i), match[i]});
  return out;
}

GicpResult AlignGicp(const PreparedCloud& source, const PreparedTarget& target,
                     const std::vector<Anchor>& anchors, const SE3& initial, const GicpOptions& o,
                     const AlignOptions& a, ThreadPool* pool) {
  Require(!a.gates.empty(), "tracking: empty gating schedule");
  Require(std::isfinite(a.alpha_scale) && a.alpha_scale > 0,
          "tracking: alpha_scale must be positive, got ", a.alpha_scale);
  Require(source.covariances.size() == source.size(), "tracking: source without covariances");
  GicpResult res;
  SE3 T = initial;
  const bool use_anchors = a.use_anchors && !anchors.empty();
  bool level_converged = false;
  // Centroid and RMS spread of the source (for the degeneracy test's coordinates).
  Vec3 centroid = Vec3::Zero();
  for (const auto& p : source.points) centroid += p.cast<double>();
  centroid /= std::max<double>(1.0, static_cast<double>(source.size()));
  double spread = 0;
  for (const auto& p : source.points) spread += (p.cast<double>() - centroid).squaredNorm();
  spread = std::sqrt(spread / std::max<double>(1.0, static_cast<double>(source.size())));
  spread = std::max(spread, 1e-3);
  // Eigen-directions of H are compared in a frame centred on the source cloud (at `pose`) with
  // rotations scaled by its spread (P maps those coordinates to the world perturbation), so that
  // eigenvalue ratios do not depend on where the world origin is or on the unit of length.
  auto ScaledFrame = [&](const SE3& pose) {
    Mat6 P = Mat6::Identity();
    P.block<3, 3>(3, 0) = so3::Hat(pose * centroid);
    P.leftCols<3>() /= spread;
    return P;
  };
  std::vector<int> hints(source.size(), -1);  // each point's latest correspondence
  Reduced last;                               // the latest linearisation, and its gate
  double last_gate = -1;
  for (double gate : a.gates) {
    target.IndexFor(gate);  // throws for a gate the target was not prepared for
    level_converged = false;
    for (int it = 0; it < o.max_iterations; ++it) {
      last = Reduce(source, target, T, gate, hints, pool);
      last_gate = gate;
      const Reduced& geo = last;
      if (geo.sys.count < o.min_correspondences && !use_anchors) break;
      Mat6 H = geo.sys.H;
      Vec6 g = geo.sys.g;
      if (use_anchors) {
        const LinearSystem anc = LinearizeAnchors(anchors, T, a.exposure ? &*a.exposure : nullptr);
        // The weight balances the two terms as for points seen at the depth's instant.
        const double k = a.exposure ? a.exposure->JacobianScale() : 1.0;
        res.alpha = a.fixed_alpha > 0 ? a.fixed_alpha
                                      : a.alpha_scale * AdaptiveAlpha(geo.sys.H, anc.H / (k * k),
                                                                      a.alpha_min, a.alpha_max);
        H += res.alpha * anc.H;
        g += res.alpha * anc.g;
        res.anchors_used = anc.count;
      }
      const double lambda = o.damping * std::max(H.trace() / 6.0, 1e-12);
      Vec6 delta;
      if (o.degeneracy_ratio > 0) {
        // Degeneracy-aware step: directions the data barely constrains (a lone plane leaves three)
        // keep the initial guess (the motion model) instead of drifting with sampling noise.
        const Mat6 P = ScaledFrame(T);
        const Mat6 Hs = P.transpose() * H * P;
        const Vec6 gs = P.transpose() * g;
        Eigen::SelfAdjointEigenSolver<Mat6> es(Hs);
        const Vec6 l = es.eigenvalues();
        const Mat6& V = es.eigenvectors();
        const double lambda_s = o.damping * std::max(Hs.trace() / 6.0, 1e-12);
        // The prior adds p I to Hs (same eigenvectors) and p times the offset from the start.
        // Anchors constrain what depth leaves; the prior stands in for them only without.
        const double p = use_anchors ? 0.0 : o.motion_prior_ratio * std::max(l(5), 0.0);
        const Vec6 gp = p > 0 ? Vec6(gs + p * (P.inverse() * (T * initial.Inverse()).Log())) : gs;
        Vec6 ds = Vec6::Zero();
        int degenerate = 0;
        for (int k = 0; k < 6; ++k) {
          if (l(k) < o.degeneracy_ratio * l(5)) {
            ++degenerate;
            continue;
          }
          ds -= (V.col(k).dot(gp) / (l(k) + p + lambda_s)) * V.col(k);
        }
        delta = P * ds;
        res.degenerate_directions = degenerate;
        if (degenerate > 0)
          log::Debug("gicp: ", degenerate, " degenerate directions, scaled eigenvalues ",
                     l.transpose());
      } else {
        delta = (H + lambda * Mat6::Identity()).ldlt().solve(-g);
      }
      if (!delta.allFinite()) break;
      T = SE3::Exp(delta) * T;
      ++res.iterations;
      if (delta.head<3>().norm() < o.rotation_eps && delta.tail<3>().norm() < o.translation_eps) {
        level_converged = true;
        break;
      }
    }
  }
  res.world_from_source = T;
  res.converged = level_converged;
  const double fine = a.gates.back();
  // A converged last level linearised at the fine gate within the eps thresholds of T: its
  // correspondences stand for the final pose's (saves a pass); otherwise measure them at T.
  const Reduced fin =
      level_converged && last_gate == fine ? last : Reduce(source, target, T, fine, hints, pool);
  res.correspondences = fin.sys.count;
  res.inlier_ratio = source.size() ? static_cast<double>(fin.sys.count) / source.size() : 0.0;
  res.fitness_rms = fin.sys.count ? std::sqrt(fin.sq_dist / fin.sys.count) : 0.0;
  res.mahalanobis = fin.sys.count ? fin.sys.error / fin.sys.count : 0.0;
  res.hessian = fin.sys.H;
  {
    // How weak the view is for depth alone: the dense term's weakest scaled eigenvalue over its
    // largest, in the same frame as the degeneracy test (anchors not included).
    const Mat6 P = ScaledFrame(T);
    const Vec6 l =
        Eigen::SelfAdjointEigenSolver<Mat6>(P.transpose() * fin.sys.H * P, Eigen::EigenvaluesOnly)
            .eigenvalues();
    res.geo_weakest_ratio = l(5) > 0 ? std::max(0.0, l(0)) / l(5) : 0.0;
  }
  return res;
}

}  // namespace nsl::tracking
