#pragma once
// Clouds with per-point covariances, the currency of GICP. Source points and map Gaussians share
// one covariance normalisation (core/gaussians.h; the floor defaults to 1e-3).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/gaussians.h"
#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/tracking/options.h"
#include "nslslam/tracking/voxel_index.h"

namespace nsl::tracking {

using Mat3f = Eigen::Matrix3f;

struct PreparedCloud {
  std::vector<Vec3f> points;       // in the frame of the depth camera
  std::vector<Mat3f> covariances;  // normalised (see above)
  std::vector<Vec3f> normals;      // unit, smallest-eigenvalue axis, facing the camera
  std::vector<Vec3f> colors;       // linear 0..1 RGB when an image was given, else empty
  std::vector<Vec3f> scales;       // metric std-dev along U's columns (ascending), for export
  std::vector<Eigen::Quaternionf> rotations;  // U as a rotation, for export
  std::vector<float> weights;  // GICP weight of each point (a source's noise model); empty = 1
  size_t size() const { return points.size(); }
};

// Normalised covariance from a raw one (see the header comment). Writes the rotation U (a proper
// rotation) and the metric std-devs sqrt(l_i) when asked.
Mat3f NormalizeCovariance(const Mat3f& raw, float eigen_floor, Mat3f* rotation = nullptr,
                          Vec3f* sigmas = nullptr);

// Covariances (and normals, scales, rotations) of `cloud.points` from their k nearest neighbours
// (self included), in parallel. `viewpoint` orients the normals.
void EstimateCovariances(PreparedCloud& cloud, int neighbors, float eigen_floor,
                         double neighbor_cell, const Vec3f& viewpoint, ThreadPool* pool);

// Back-projects a depth image: pixel-grid subsampling, voxel averaging, thinning to max_points,
// then EstimateCovariances. Points are in the camera frame, in pixel scan order of their first
// pixel. rgb may be null. Throws nsl::Error for a size mismatch or invalid options.
PreparedCloud PrepareDepthCloud(const DepthImage& depth, const ImageRgb8* rgb,
                                const PinholeCamera& camera, const CloudOptions& options,
                                ThreadPool* pool);

// Sets cloud.weights from the depth-noise model (points in the camera frame); clears them for
// DepthNoise::kNone.
void SetDepthNoiseWeights(const GicpOptions& options, PreparedCloud& cloud);

// Point cloud in another frame: points, covariances and normals transformed by T.
PreparedCloud TransformCloud(const PreparedCloud& cloud, const SE3& T);

// The points `indices` of a cloud (ascending), with every per-point array that `cloud` fills.
// The result's arrays hold exactly their size, so a kept subset frees the rest.
PreparedCloud SelectPoints(const PreparedCloud& cloud, const std::vector<size_t>& indices);

// Appends point i of `cloud` to `out` as a Gaussian: its covariance, scales and rotation, grey
// where the cloud has no colour, opacity 0.9; with_normals also appends its normal (leave it out
// where the Gaussians join others that have none).
void AppendAsGaussian(const PreparedCloud& cloud, size_t i, bool with_normals, GaussianSet* out);

}  // namespace nsl::tracking
