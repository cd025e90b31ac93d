#include "nslslam/tracking/anchors.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "nslslam/core/error.h"

namespace nsl::tracking {

struct FeatureExtractor::Impl {
  AnchorOptions options;
  cv::Ptr<cv::Feature2D> detector;
};

FeatureExtractor::FeatureExtractor(const AnchorOptions& options)
    : impl_(std::make_unique<Impl>()) {
  options.Validate();
  impl_->options = options;
  if (options.detector == "orb") {
    impl_->detector = cv::ORB::create(options.max_keypoints);
  } else if (options.detector == "akaze") {
    impl_->detector = cv::AKAZE::create();
  } else if (options.detector == "sift") {
    impl_->detector = cv::SIFT::create(options.max_keypoints);
  } else {
    Fail("tracking.anchor.detector must be orb, akaze or sift, got '", options.detector, "'");
  }
}

FeatureExtractor::~FeatureExtractor() = default;

FeatureSet FeatureExtractor::Extract(const ImageRgb8& rgb, const DepthImage& depth,
                                     const PinholeCamera& cam) {
  Require(rgb.SameSize(depth) && depth.SameSize(cam.width, cam.height),
          "anchors: colour, depth and camera sizes differ");
  const AnchorOptions& o = impl_->options;
  cv::Mat gray(rgb.height(), rgb.width(), CV_8UC1);
  for (int y = 0; y < rgb.height(); ++y) {
    const Rgb8* src = rgb.row(y);
    uint8_t* dst = gray.ptr<uint8_t>(y);
    for (int x = 0; x < rgb.width(); ++x)
      dst[x] = static_cast<uint8_t>((77 * src[x].r + 150 * src[x].g + 29 * src[x].b + 128) >> 8);
  }
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  impl_->detector->detectAndCompute(gray, cv::noArray(), kps, desc);
  if (static_cast<int>(kps.size()) > o.max_keypoints) {
    // AKAZE has no budget of its own: keep the strongest.
    std::vector<int> order(kps.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return kps[a].response > kps[b].response; });
    order.resize(static_cast<size_t>(o.max_keypoints));
    std::sort(order.begin(), order.end());
    std::vector<cv::KeyPoint> k2;
    cv::Mat d2;
    for (int i : order) {
      k2.push_back(kps[i]);
      d2.push_back(desc.row(i));
    }
    kps.swap(k2);
    desc = d2;
  }
  FeatureSet fs;
  fs.detector = o.detector;
  fs.binary = desc.empty() || desc.depth() == CV_8U;
  fs.descriptor_size = desc.cols;
  const float zmin = static_cast<float>(o.min_depth), zmax = static_cast<float>(o.max_depth);
  for (size_t i = 0; i < kps.size(); ++i) {
    const int u = static_cast<int>(std::lround(kps[i].pt.x));
    const int v = static_cast<int>(std::lround(kps[i].pt.y));
    if (u < 1 || v < 1 || u >= cam.width - 1 || v >= cam.height - 1) continue;
    const float z = depth(u, v);
    if (!(z > zmin && z < zmax)) continue;
    float lo = z, hi = z;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const float w = depth(u + dx, v + dy);
        lo = std::min(lo, w);
        hi = std::max(hi, w);
      }
    if (!(lo > 0) || hi - lo > 0.05f * z) continue;  // depth edge or hole: unreliable
    fs.pixels.emplace_back(kps[i].pt.x, kps[i].pt.y);
    fs.points.push_back(cam.Backproject(kps[i].pt.x, kps[i].pt.y, z).cast<float>());
    const cv::Mat row = desc.row(static_cast<int>(i));
    if (fs.binary)
      fs.binary_descriptors.insert(fs.binary_descriptors.end(), row.ptr<uint8_t>(),
                                   row.ptr<uint8_t>() + desc.cols);
    else
      fs.float_descriptors.insert(fs.float_descriptors.end(), row.ptr<float>(),
                                  row.ptr<float>() + desc.cols);
  }
  return fs;
}

namespace {

cv::Mat DescriptorMat(const FeatureSet& f) {
  // A view, no copy (OpenCV never writes through it here).
  if (f.binary)
    return cv::Mat(static_cast<int>(f.size()), f.descriptor_size, CV_8U,
                   const_cast<uint8_t*>(f.binary_descriptors.data()));
  return cv::Mat(static_cast<int>(f.size()), f.descriptor_size, CV_32F,
                 const_cast<float*>(f.float_descriptors.data()));
}

}  // namespace

std::vector<FeatureMatch> MatchFeatures(const FeatureSet& q, const FeatureSet& t, double ratio,
                                        bool mutual) {
  std::vector<FeatureMatch> out;
  if (q.size() < 2 || t.size() < 2) return out;
  Require(q.binary == t.binary && q.descriptor_size == t.descriptor_size,
          "anchors: cannot match ", q.detector, " descriptors against ", t.detector);
  const cv::Mat dq = DescriptorMat(q), dt = DescriptorMat(t);
  cv::BFMatcher matcher(q.binary ? cv::NORM_HAMMING : cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> knn;
  matcher.knnMatch(dq, dt, knn, 2);
  std::vector<int> back;
  if (mutual) {
    std::vector<cv::DMatch> rev;
    matcher.match(dt, dq, rev);
    back.assign(t.size(), -1);
    for (const auto& m : rev) back[static_cast<size_t>(m.queryIdx)] = m.trainIdx;
  }
  for (const auto& k : knn) {
    if (k.size() < 2) continue;
    const cv::DMatch& best = k[0];
    if (!(best.distance < ratio * k[1].distance)) continue;
    if (mutual && back[static_cast<size_t>(best.trainIdx)] != best.queryIdx) continue;
    const float conf = k[1].distance > 0 ? 1.0f - best.distance / k[1].distance : 1.0f;
    out.push_back(FeatureMatch{best.queryIdx, best.trainIdx, best.distance,
                               std::clamp(conf, 1e-3f, 1.0f)});
  }
  return out;
}

SE3 FitRigid(const std::vector<Vec3>& a, const std::vector<Vec3>& b, const std::vector<int>& idx) {
  if (idx.size() < 3) return SE3();
  Vec3 ca = Vec3::Zero(), cb = Vec3::Zero();
  for (int i : idx) {
    ca += a[static_cast<size_t>(i)];
    cb += b[static_cast<size_t>(i)];
  }
  ca /= static_cast<double>(idx.size());
  cb /= static_cast<double>(idx.size());
  Mat3 S = Mat3::Zero();
  for (int i : idx) S += (b[static_cast<size_t>(i)] - cb) * (a[static_cast<size_t>(i)] - ca).transpose();
  Eigen::JacobiSVD<Mat3> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  const Mat3 R = svd.matrixU() * D * svd.matrixV().transpose();
  return SE3(so3::Orthonormalize(R), cb - R * ca);
}

RansacResult RansacRigid(const std::vector<Vec3>& a, const std::vector<Vec3>& b, double threshold,
                         int iterations, uint64_t seed) {
  Require(a.size() == b.size(), "anchors: RANSAC needs equally many points on both sides");
  RansacResult best;
  const size_t n = a.size();
  if (n < 3) return best;
  uint64_t state = seed * 0x9E3779B97F4A7C15ULL + 0x632BE59BD9B4E019ULL;
  auto next = [&state]() {
    uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  };
  const double t2 = threshold * threshold;
  auto inliers_of = [&](const SE3& T) {
    std::vector<int> in;
    for (size_t i = 0; i < n; ++i)
      if ((T * a[i] - b[i]).squaredNorm() < t2) in.push_back(static_cast<int>(i));
    return in;
  };
  for (int it = 0; it < iterations; ++it) {
    int s[3];
    s[0] = static_cast<int>(next() % n);
    do s[1] = static_cast<int>(next() % n); while (s[1] == s[0]);
    do s[2] = static_cast<int>(next() % n); while (s[2] == s[0] || s[2] == s[1]);
    // Degenerate (nearly collinear) samples determine no rotation.
    const Vec3 e1 = a[static_cast<size_t>(s[1])] - a[static_cast<size_t>(s[0])];
    const Vec3 e2 = a[static_cast<size_t>(s[2])] - a[static_cast<size_t>(s[0])];
    if (e1.cross(e2).norm() < 1e-4) continue;
    const SE3 T = FitRigid(a, b, {s[0], s[1], s[2]});
    std::vector<int> in = inliers_of(T);
    if (in.size() > best.inliers.size()) {
      best.inliers = std::move(in);
      best.b_from_a = T;
    }
    if (best.inliers.size() == n) break;
  }
  if (best.inliers.size() < 3) return RansacResult{};
  // Refit on the inliers and take the inliers of the refined model (twice).
  for (int r = 0; r < 2; ++r) {
    const SE3 T = FitRigid(a, b, best.inliers);
    std::vector<int> in = inliers_of(T);
    if (in.size() < best.inliers.size()) break;
    best.b_from_a = T;
    best.inliers = std::move(in);
  }
  best.ok = best.inliers.size() >= 3;
  return best;
}

}  // namespace nsl::tracking
