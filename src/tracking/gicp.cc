#include "nslslam/tracking/gicp.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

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

inline void Accumulate(LinearSystem& s, const Mat36& J, const Mat3& M, const Vec3& r) {
  const Eigen::Matrix<double, 6, 3> JtM = J.transpose() * M;
  s.H.noalias() += JtM * J;
  s.g.noalias() += JtM * r;
  s.error += r.dot(M * r);
  ++s.count;
}

struct Reduced {
  LinearSystem sys;
  double sq_dist = 0;  // sum |r|^2
};

// One pass over the source at pose T: nearest Gaussians within `gate`, normal equations.
Reduced Reduce(const PreparedCloud& src, const GaussianSet& tgt, const VoxelHashIndex& index,
               const SE3& T, double gate, ThreadPool* pool) {
  const size_t n = src.size();
  const size_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<Reduced> parts(blocks);
  const Mat3 R = T.Rotation();
  const Vec3 t = T.Translation();
  const float g = static_cast<float>(gate);
  ForBlocks(pool, n, [&](size_t b, size_t begin, size_t end) {
    Reduced& out = parts[b];
    for (size_t i = begin; i < end; ++i) {
      const Vec3 q = R * src.points[i].cast<double>() + t;
      const Neighbor nb = index.Nearest(q.cast<float>(), g);
      if (nb.index < 0) continue;
      const size_t j = static_cast<size_t>(nb.index);
      const Mat3 C = tgt.covariances[j].cast<double>() +
                     R * src.covariances[i].cast<double>() * R.transpose();
      const Mat3 M = C.inverse();
      const Vec3 r = q - tgt.means[j].cast<double>();
      Mat36 J;
      J.leftCols<3>() = -so3::Hat(q);
      J.rightCols<3>().setIdentity();
      Accumulate(out.sys, J, M, r);
      out.sq_dist += r.squaredNorm();
    }
  });
  Reduced total;
  for (const auto& p : parts) {
    total.sys.H += p.sys.H;
    total.sys.g += p.sys.g;
    total.sys.error += p.sys.error;
    total.sys.count += p.sys.count;
    total.sq_dist += p.sq_dist;
  }
  return total;
}

}  // namespace

void GicpOptions::Validate() const {
  Require(max_iterations >= 1 && max_iterations <= 1000,
          "tracking.gicp.max_iterations must be in [1, 1000]");
  Require(fine_gate > 0 && coarse_gate >= fine_gate && coarse_gate <= 5.0,
          "tracking.gicp.coarse_gate must be in [fine_gate, 5] and fine_gate positive");
  Require(levels >= 1 && levels <= 10, "tracking.gicp.levels must be in [1, 10]");
  Require(relocalize_gate >= coarse_gate && relocalize_gate <= 5.0,
          "tracking.gicp.relocalize_gate must be in [coarse_gate, 5] m");
  Require(rotation_eps > 0 && translation_eps > 0,
          "tracking.gicp.rotation_eps and translation_eps must be positive");
  Require(damping >= 0 && damping < 1, "tracking.gicp.damping must be in [0, 1)");
  Require(degeneracy_ratio >= 0 && degeneracy_ratio < 1,
          "tracking.gicp.degeneracy_ratio must be in [0, 1)");
  Require(min_correspondences >= 6, "tracking.gicp.min_correspondences must be at least 6");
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
                               const std::vector<double>& gates)
    : snapshot_(std::move(snapshot)), gates_(gates) {
  Require(snapshot_ != nullptr, "tracking: null map snapshot");
  for (double g : gates_) indices_.emplace_back(snapshot_->gaussians.means, g);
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
  LinearSystem s;
  const Mat3 Rw = weights_at.Rotation();
  for (const auto& c : pairs) {
    const size_t i = static_cast<size_t>(c.source), j = static_cast<size_t>(c.target);
    const Mat3 C = target.covariances[j].cast<double>() +
                   Rw * source.covariances[i].cast<double>() * Rw.transpose();
    Mat36 J;
    const Vec3 r = GicpResidual(T, source.points[i].cast<double>(), target.means[j].cast<double>(), &J);
    Accumulate(s, J, C.inverse(), r);
  }
  return s;
}

LinearSystem LinearizeAnchors(const std::vector<Anchor>& anchors, const SE3& T) {
  LinearSystem s;
  for (const auto& a : anchors) {
    Mat36 J;
    const Vec3 r = GicpResidual(T, a.a, a.b, &J);
    Accumulate(s, J, a.c * Mat3::Identity(), r);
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
  const VoxelHashIndex& index = target.IndexFor(gate);
  std::vector<int> match(source.size(), -1);
  ForBlocks(pool, source.size(), [&](size_t, size_t b, size_t e) {
    for (size_t i = b; i < e; ++i)
      match[i] = index.Nearest((T * source.points[i].cast<double>()).cast<float>(),
                               static_cast<float>(gate))
                     .index;
  });
  std::vector<Correspondence> out;
  for (size_t i = 0; i < match.size(); ++i)
    if (match[i] >= 0) out.push_back(Correspondence{static_cast<int>(i), match[i]});
  return out;
}

GicpResult AlignGicp(const PreparedCloud& source, const PreparedTarget& target,
                     const std::vector<Anchor>& anchors, const SE3& initial,
                     const GicpOptions& o, const AlignOptions& a, ThreadPool* pool) {
  Require(!a.gates.empty(), "tracking: empty gating schedule");
  Require(source.covariances.size() == source.size(), "tracking: source without covariances");
  GicpResult res;
  SE3 T = initial;
  const GaussianSet& tgt = target.gaussians();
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
  for (double gate : a.gates) {
    const VoxelHashIndex& index = target.IndexFor(gate);
    level_converged = false;
    for (int it = 0; it < o.max_iterations; ++it) {
      const Reduced geo = Reduce(source, tgt, index, T, gate, pool);
      if (geo.sys.count < o.min_correspondences && !use_anchors) break;
      Mat6 H = geo.sys.H;
      Vec6 g = geo.sys.g;
      if (use_anchors) {
        const LinearSystem anc = LinearizeAnchors(anchors, T);
        res.alpha = a.fixed_alpha > 0 ? a.fixed_alpha
                                      : AdaptiveAlpha(geo.sys.H, anc.H, a.alpha_min, a.alpha_max);
        H += res.alpha * anc.H;
        g += res.alpha * anc.g;
        res.anchors_used = anc.count;
      }
      const double lambda = o.damping * std::max(H.trace() / 6.0, 1e-12);
      Vec6 delta;
      if (o.degeneracy_ratio > 0) {
        // Degeneracy-aware step: directions the data barely constrains (a lone plane leaves three)
        // keep the initial guess (the motion model) instead of drifting with sampling noise.
        // Eigen-directions are compared in a frame centred on the source cloud with rotations
        // scaled by its spread (P maps those coordinates to the world perturbation), so that the
        // ratio does not depend on where the world origin is or on the unit of length.
        const Vec3 c = T * centroid;
        Mat6 P = Mat6::Identity();
        P.block<3, 3>(3, 0) = so3::Hat(c);
        P.leftCols<3>() /= spread;
        const Mat6 Hs = P.transpose() * H * P;
        const Vec6 gs = P.transpose() * g;
        Eigen::SelfAdjointEigenSolver<Mat6> es(Hs);
        const Vec6 l = es.eigenvalues();
        const Mat6& V = es.eigenvectors();
        const double lambda_s = o.damping * std::max(Hs.trace() / 6.0, 1e-12);
        Vec6 ds = Vec6::Zero();
        int degenerate = 0;
        for (int k = 0; k < 6; ++k) {
          if (l(k) < o.degeneracy_ratio * l(5)) {
            ++degenerate;
            continue;
          }
          ds -= (V.col(k).dot(gs) / (l(k) + lambda_s)) * V.col(k);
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
  const Reduced fin = Reduce(source, tgt, target.IndexFor(fine), T, fine, pool);
  res.correspondences = fin.sys.count;
  res.inlier_ratio = source.size() ? static_cast<double>(fin.sys.count) / source.size() : 0.0;
  res.fitness_rms = fin.sys.count ? std::sqrt(fin.sq_dist / fin.sys.count) : 0.0;
  res.mahalanobis = fin.sys.count ? fin.sys.error / fin.sys.count : 0.0;
  res.hessian = fin.sys.H;
  return res;
}

}  // namespace nsl::tracking
