#include "nslslam/tracking/anchors.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "nslslam/core/error.h"
#include "nslslam/core/point_fit.h"

namespace nsl::tracking {

struct FeatureExtractor::Impl {
  AnchorOptions options;
  cv::Ptr<cv::Feature2D> detector;
  cv::Ptr<cv::Feature2D> weak_texture_detector;  // ORB at fast_threshold_low, or null
};

FeatureExtractor::FeatureExtractor(const AnchorOptions& options) : impl_(std::make_unique<Impl>()) {
  options.Validate();
  impl_->options = options;
  switch (options.detector) {
    case Detector::kOrb: {
      // OpenCV's defaults apart from the FAST threshold (the pyramid: 8 levels of 1.2).
      auto orb = [&](int fast) {
        return cv::ORB::create(options.max_keypoints, 1.2f, 8, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31,
                               fast);
      };
      impl_->detector = orb(options.fast_threshold);
      if (options.fast_threshold_low > 0 && options.fast_threshold_low < options.fast_threshold)
        impl_->weak_texture_detector = orb(options.fast_threshold_low);
      break;
    }
    case Detector::kAkaze:
      impl_->detector = cv::AKAZE::create();
      break;
    case Detector::kSift:
      impl_->detector = cv::SIFT::create(options.max_keypoints);
      break;
  }
}

FeatureExtractor::~FeatureExtractor() = default;

SE3 RollingShutter::MiddleFromRow(double y, int height) const {
  if (!active()) return SE3();
  return SE3::Exp(readout * RollingShutterRowShare(y, height) * *twist);
}

FeatureSet FeatureExtractor::Extract(const ImageRgb8& rgb, const DepthImage& depth,
                                     const PinholeCamera& cam, const SE3& depth_from_rgb,
                                     const RollingShutter& shutter) {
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
  if (impl_->weak_texture_detector && static_cast<int>(kps.size()) < o.min_keypoints) {
    impl_->weak_texture_detector->detectAndCompute(gray, cv::noArray(), kps, desc);
  }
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
  // cv::ORB's default pyramid (the detector is created with it): scale factor 1.2 per level,
  // KeyPoint::octave = the level. Other detectors' octaves mean other things: scale 1.
  const bool orb_pyramid = o.detector == Detector::kOrb;
  const bool rolls = shutter.active();
  const bool moved = rolls || !depth_from_rgb.Matrix().isIdentity(0.0);
  const SE3 rgb_from_depth = depth_from_rgb.Inverse();
  auto inside = [&](const Eigen::Vector2d& p) {
    return p.x() >= 1 && p.y() >= 1 && p.x() <= cam.width - 2 && p.y() <= cam.height - 2;
  };
  for (size_t i = 0; i < kps.size(); ++i) {
    // Where the keypoint's ray meets the depth image.
    Eigen::Vector2d at(kps[i].pt.x, kps[i].pt.y);
    if (moved) {
      const SE3 depth_from_row =
          rolls ? depth_from_rgb * shutter.MiddleFromRow(at.y(), cam.height) : depth_from_rgb;
      const Mat3 R = depth_from_row.Rotation();
      const Vec3 origin = depth_from_row.Translation();
      const Vec3 ray = R * cam.Backproject(at.x(), at.y(), 1.0);
      if (!(ray.z() > 1e-6)) continue;
      at = cam.Project(ray);
      if (!inside(at)) continue;
      // The ray's point at the depth found there, seen from the depth camera.
      const float z0 =
          depth(static_cast<int>(std::lround(at.x())), static_cast<int>(std::lround(at.y())));
      if (!(z0 > 0)) continue;
      const Vec3 p = origin + ((z0 - origin.z()) / ray.z()) * ray;
      if (!(p.z() > 1e-3)) continue;
      at = cam.Project(p);
      if (!inside(at)) continue;
    }
    const int u = static_cast<int>(std::lround(at.x()));
    const int v = static_cast<int>(std::lround(at.y()));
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
    const Vec3 point = cam.Backproject(at.x(), at.y(), z);
    if (rolls) {
      const Vec3 in_middle = rgb_from_depth * point;
      if (!(in_middle.z() > 1e-3)) continue;
      fs.pixels.push_back(cam.Project(in_middle).cast<float>());
    } else {
      fs.pixels.emplace_back(kps[i].pt.x, kps[i].pt.y);
    }
    fs.detected.emplace_back(kps[i].pt.x, kps[i].pt.y);
    fs.scales.push_back(orb_pyramid ? static_cast<float>(std::pow(1.2, std::max(0, kps[i].octave)))
                                    : 1.0f);
    fs.points.push_back(point.cast<float>());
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

// Binary descriptors: Hamming distances by 64-bit popcount over rows padded to whole words.
// Every query row is compared with every train row once; the row-wise best two give the ratio
// test, the column-wise best (per block of query rows, merged in order) the mutual check. Ties go
// to the smaller index, as with a sequential scan.
struct BinaryRows {
  int rows = 0, words = 0;
  std::vector<uint64_t> data;  // rows x words, zero-padded
  explicit BinaryRows(const FeatureSet& f) : rows(static_cast<int>(f.size())) {
    const size_t bytes = static_cast<size_t>(f.descriptor_size);
    words = static_cast<int>((bytes + 7) / 8);
    data.assign(static_cast<size_t>(rows) * static_cast<size_t>(words), 0);
    for (int r = 0; r < rows; ++r)
      std::memcpy(&data[static_cast<size_t>(r) * static_cast<size_t>(words)],
                  &f.binary_descriptors[static_cast<size_t>(r) * bytes], bytes);
  }
  const uint64_t* row(int r) const {
    return &data[static_cast<size_t>(r) * static_cast<size_t>(words)];
  }
};

struct RowBest {
  int d1 = std::numeric_limits<int>::max(), d2 = std::numeric_limits<int>::max();
  int i1 = -1;
};
struct ColBest {
  int d = std::numeric_limits<int>::max();
  int i = -1;
};

// The matches of the first `n` query rows: Lowe's ratio test on each row's two best distances,
// the mutual check against each train column's best, confidence 1 - d1 / d2.
std::vector<FeatureMatch> SelectMatches(const std::vector<RowBest>& rows,
                                        const std::vector<ColBest>& cols, int n, double ratio,
                                        bool mutual) {
  std::vector<FeatureMatch> out;
  for (int i = 0; i < n; ++i) {
    const RowBest& rb = rows[static_cast<size_t>(i)];
    if (rb.i1 < 0 || rb.d2 == std::numeric_limits<int>::max()) continue;
    const float d1 = static_cast<float>(rb.d1), d2 = static_cast<float>(rb.d2);
    if (!(d1 < ratio * d2)) continue;
    if (mutual && cols[static_cast<size_t>(rb.i1)].i != i) continue;
    const float conf = d2 > 0 ? 1.0f - d1 / d2 : 1.0f;
    out.push_back(FeatureMatch{i, rb.i1, d1, std::clamp(conf, 1e-3f, 1.0f)});
  }
  return out;
}

template <int kWords>
__attribute__((always_inline)) inline int Hamming(const uint64_t* a, const uint64_t* b, int words) {
  int d = 0;
  const int n = kWords > 0 ? kWords : words;
  for (int w = 0; w < n; ++w) d += __builtin_popcountll(a[w] ^ b[w]);
  return d;
}

// Rows [q0, q1) of the query against all train rows.
template <int kWords>
__attribute__((always_inline)) inline void MatchRowsImpl(const BinaryRows& q, const BinaryRows& t,
                                                         int q0, int q1, RowBest* rows,
                                                         ColBest* cols) {
  for (int i = q0; i < q1; ++i) {
    const uint64_t* a = q.row(i);
    RowBest rb;
    for (int j = 0; j < t.rows; ++j) {
      const int d = Hamming<kWords>(a, t.row(j), q.words);
      if (d < rb.d1) {
        rb.d2 = rb.d1;
        rb.d1 = d;
        rb.i1 = j;
      } else if (d < rb.d2) {
        rb.d2 = d;
      }
      if (d < cols[j].d) cols[j] = ColBest{d, i};
    }
    rows[i] = rb;
  }
}

void MatchRowsPortable(const BinaryRows& q, const BinaryRows& t, int q0, int q1, RowBest* rows,
                       ColBest* cols) {
  if (q.words == 4)
    MatchRowsImpl<4>(q, t, q0, q1, rows, cols);
  else
    MatchRowsImpl<0>(q, t, q0, q1, rows, cols);
}

#if defined(__x86_64__) && defined(__GNUC__)
// The same with the hardware popcount instruction (the default x86-64 target lacks it).
__attribute__((target("popcnt"))) void MatchRowsPopcnt(const BinaryRows& q, const BinaryRows& t,
                                                       int q0, int q1, RowBest* rows,
                                                       ColBest* cols) {
  if (q.words == 4)
    MatchRowsImpl<4>(q, t, q0, q1, rows, cols);
  else
    MatchRowsImpl<0>(q, t, q0, q1, rows, cols);
}

// 256-bit descriptors (ORB) with AVX-512 VPOPCNTDQ: eight train rows per step, from word planes
// (plane w holds word w of every train row, padded to a multiple of 8 rows; the padding lanes are
// masked out). Per lane the same sequential
// rules as MatchRowsImpl (strict < keeps the smaller index); the lanes are merged so that the
// result equals the scalar scan: the best is the smallest lane best (smallest index on ties), the
// second best the smaller of the other lanes' bests and every lane's second best. Column bests
// are kept per train row with strict < over ascending query rows, as in the scan.
__attribute__((target("avx512f,avx512vpopcntdq"))) void MatchRowsAvx512(
    const BinaryRows& q, const uint64_t* planes, int padded, int q0, int q1, RowBest* rows,
    int64_t* col_d, int64_t* col_i, int train_rows) {
  const __m512i lane = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
  const __m512i big = _mm512_set1_epi64(std::numeric_limits<int>::max());
  for (int i = q0; i < q1; ++i) {
    const uint64_t* a = q.row(i);
    const __m512i a0 = _mm512_set1_epi64(static_cast<long long>(a[0]));
    const __m512i a1 = _mm512_set1_epi64(static_cast<long long>(a[1]));
    const __m512i a2 = _mm512_set1_epi64(static_cast<long long>(a[2]));
    const __m512i a3 = _mm512_set1_epi64(static_cast<long long>(a[3]));
    const __m512i iv = _mm512_set1_epi64(i);
    __m512i d1 = big, d2 = big, i1 = _mm512_set1_epi64(-1);
    for (int j = 0; j < padded; j += 8) {
      const __m512i x0 = _mm512_loadu_si512(planes + j);
      const __m512i x1 = _mm512_loadu_si512(planes + padded + j);
      const __m512i x2 = _mm512_loadu_si512(planes + 2 * padded + j);
      const __m512i x3 = _mm512_loadu_si512(planes + 3 * padded + j);
      __m512i d = _mm512_add_epi64(_mm512_popcnt_epi64(_mm512_xor_si512(x0, a0)),
                                   _mm512_popcnt_epi64(_mm512_xor_si512(x1, a1)));
      d = _mm512_add_epi64(d, _mm512_add_epi64(_mm512_popcnt_epi64(_mm512_xor_si512(x2, a2)),
                                               _mm512_popcnt_epi64(_mm512_xor_si512(x3, a3))));
      const __m512i jv = _mm512_add_epi64(_mm512_set1_epi64(j), lane);
      const __mmask8 real =
          static_cast<__mmask8>(_mm512_cmplt_epi64_mask(jv, _mm512_set1_epi64(train_rows)));
      d = _mm512_mask_blend_epi64(real, big, d);
      // Row: new best where d < d1 (the old best becomes the second), else second where d < d2.
      const __mmask8 better = _mm512_cmplt_epi64_mask(d, d1);
      const __mmask8 second = static_cast<__mmask8>(~better) & _mm512_cmplt_epi64_mask(d, d2);
      d2 = _mm512_mask_blend_epi64(better, _mm512_mask_blend_epi64(second, d2, d), d1);
      d1 = _mm512_mask_blend_epi64(better, d1, d);
      i1 = _mm512_mask_blend_epi64(better, i1, jv);
      // Columns.
      const __m512i cd = _mm512_loadu_si512(col_d + j);
      const __mmask8 col = _mm512_cmplt_epi64_mask(d, cd) & real;
      _mm512_mask_storeu_epi64(col_d + j, col, d);
      _mm512_mask_storeu_epi64(col_i + j, col, iv);
    }
    alignas(64) int64_t l1[8], l2[8], li[8];
    _mm512_store_si512(l1, d1);
    _mm512_store_si512(l2, d2);
    _mm512_store_si512(li, i1);
    RowBest rb;
    int best_lane = -1;
    for (int l = 0; l < 8; ++l) {
      if (li[l] < 0) continue;
      if (best_lane < 0 || l1[l] < l1[best_lane] ||
          (l1[l] == l1[best_lane] && li[l] < li[best_lane]))
        best_lane = l;
    }
    if (best_lane >= 0) {
      rb.d1 = static_cast<int>(l1[best_lane]);
      rb.i1 = static_cast<int>(li[best_lane]);
      int64_t sec = std::numeric_limits<int>::max();
      for (int l = 0; l < 8; ++l) {
        sec = std::min(sec, l2[l]);
        if (l != best_lane && li[l] >= 0) sec = std::min(sec, l1[l]);
      }
      rb.d2 = static_cast<int>(sec);
    }
    rows[i] = rb;
  }
}
#endif

// The kernels MatchBinary runs (see BinaryMatchKernelName).
enum class BinaryKernel { kScalar, kPopcnt, kAvx512 };

BinaryKernel PickBinaryKernel(const std::string& name) {
  Require(name == "auto" || name == "avx512" || name == "popcnt" || name == "scalar",
          "anchors: unknown binary matching kernel '", name, "' (auto, avx512, popcnt, scalar)");
  Require(BinaryMatchKernelAvailable(name), "anchors: the ", name,
          " binary matching kernels are not available on this CPU/build");
  const std::string pick = name == "auto" ? BinaryMatchKernelName() : name;
  if (pick == "avx512") return BinaryKernel::kAvx512;
  if (pick == "popcnt") return BinaryKernel::kPopcnt;
  return BinaryKernel::kScalar;
}

std::vector<FeatureMatch> MatchBinary(const FeatureSet& q, const FeatureSet& t, double ratio,
                                      bool mutual, ThreadPool* pool, BinaryKernel kernel_set) {
  const BinaryRows bq(q), bt(t);
  constexpr int kBlock = 128;
  const int blocks = (bq.rows + kBlock - 1) / kBlock;
  std::vector<RowBest> rows(static_cast<size_t>(bq.rows));
  std::vector<ColBest> cols(static_cast<size_t>(blocks) * static_cast<size_t>(bt.rows));
  // fn(block, first query row, end query row) for every block, on the pool when there is one.
  auto for_blocks = [&](auto&& fn) {
    auto run = [&](size_t b0, size_t b1) {
      for (size_t b = b0; b < b1; ++b) {
        const int q0 = static_cast<int>(b) * kBlock;
        fn(b, q0, std::min(bq.rows, q0 + kBlock));
      }
    };
    if (pool && blocks > 1)
      pool->ParallelFor(static_cast<size_t>(blocks), run);
    else
      run(0, static_cast<size_t>(blocks));
  };
#if defined(__x86_64__) && defined(__GNUC__)
  if (kernel_set == BinaryKernel::kAvx512 && bq.words == 4 && bt.rows > 0) {
    // Word planes of the train rows; per block of query rows its own column bests.
    const int padded = (bt.rows + 7) / 8 * 8;
    std::vector<uint64_t> planes(4 * static_cast<size_t>(padded), ~uint64_t{0});
    for (int j = 0; j < bt.rows; ++j)
      for (int w = 0; w < 4; ++w) planes[static_cast<size_t>(w) * padded + j] = bt.row(j)[w];
    std::vector<int64_t> col_d(static_cast<size_t>(blocks) * padded,
                               std::numeric_limits<int>::max());
    std::vector<int64_t> col_i(static_cast<size_t>(blocks) * padded, -1);
    for_blocks([&](size_t b, int q0, int q1) {
      MatchRowsAvx512(bq, planes.data(), padded, q0, q1, rows.data(),
                      &col_d[b * static_cast<size_t>(padded)],
                      &col_i[b * static_cast<size_t>(padded)], bt.rows);
    });
    for (int b = 0; b < blocks; ++b)
      for (int j = 0; j < bt.rows; ++j) {
        const size_t k = static_cast<size_t>(b) * padded + static_cast<size_t>(j);
        cols[static_cast<size_t>(b) * static_cast<size_t>(bt.rows) + static_cast<size_t>(j)] =
            ColBest{static_cast<int>(col_d[k]), static_cast<int>(col_i[k])};
      }
  } else
#endif
  {
    using Kernel = void (*)(const BinaryRows&, const BinaryRows&, int, int, RowBest*, ColBest*);
    Kernel kernel = MatchRowsPortable;
#if defined(__x86_64__) && defined(__GNUC__)
    // The avx512 set hands other descriptor sizes to the popcnt one (where the CPU has it).
    if (kernel_set == BinaryKernel::kPopcnt ||
        (kernel_set == BinaryKernel::kAvx512 && BinaryMatchKernelAvailable("popcnt")))
      kernel = MatchRowsPopcnt;
#else
    static_cast<void>(kernel_set);  // off x86 only the scalar set
#endif
    for_blocks([&](size_t b, int q0, int q1) {
      kernel(bq, bt, q0, q1, rows.data(), &cols[b * static_cast<size_t>(bt.rows)]);
    });
  }
  // Column-wise best over the blocks, in block (= query index) order.
  for (int b = 1; b < blocks; ++b)
    for (int j = 0; j < bt.rows; ++j) {
      const ColBest& c =
          cols[static_cast<size_t>(b) * static_cast<size_t>(bt.rows) + static_cast<size_t>(j)];
      if (c.d < cols[static_cast<size_t>(j)].d) cols[static_cast<size_t>(j)] = c;
    }
  return SelectMatches(rows, cols, bq.rows, ratio, mutual);
}

}  // namespace

bool BinaryMatchKernelAvailable(const std::string& name) {
  if (name == "scalar" || name == "auto") return true;
#if defined(__x86_64__) && defined(__GNUC__)
  if (name == "popcnt") return __builtin_cpu_supports("popcnt");
  if (name == "avx512")
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vpopcntdq");
#endif
  return false;
}

std::string BinaryMatchKernelName() {
  if (BinaryMatchKernelAvailable("avx512")) return "avx512";
  if (BinaryMatchKernelAvailable("popcnt")) return "popcnt";
  return "scalar";
}

std::vector<FeatureMatch> MatchFeatures(const FeatureSet& q, const FeatureSet& t, double ratio,
                                        bool mutual, ThreadPool* pool, const std::string& kernel) {
  const BinaryKernel kernel_set = PickBinaryKernel(kernel);
  std::vector<FeatureMatch> out;
  if (q.size() < 2 || t.size() < 2) return out;
  Require(q.binary == t.binary && q.descriptor_size == t.descriptor_size, "anchors: cannot match ",
          ToName(q.detector), " descriptors against ", ToName(t.detector));
  if (q.binary) return MatchBinary(q, t, ratio, mutual, pool, kernel_set);
  const cv::Mat dq = DescriptorMat(q), dt = DescriptorMat(t);
  cv::BFMatcher matcher(cv::NORM_L2);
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
    out.push_back(
        FeatureMatch{best.queryIdx, best.trainIdx, best.distance, std::clamp(conf, 1e-3f, 1.0f)});
  }
  return out;
}

std::vector<FeatureMatch> MatchFeaturesGuided(const FeatureSet& q, const FeatureSet& t,
                                              const std::vector<Eigen::Vector2f>& predicted,
                                              double radius, double ratio, bool mutual) {
  std::vector<FeatureMatch> out;
  Require(predicted.size() == t.size(), "anchors: ", predicted.size(), " predicted pixels for ",
          t.size(), " train features");
  if (q.size() < 2 || t.size() < 2) return out;
  Require(q.binary && t.binary && q.descriptor_size == t.descriptor_size,
          "anchors: guided matching needs equal binary descriptors (", ToName(q.detector), " vs ",
          ToName(t.detector), ")");
  const BinaryRows bq(q), bt(t);
  // Grid over the query pixels, cells of `radius`.
  const float r = static_cast<float>(std::max(radius, 1.0));
  float xmax = 0, ymax = 0;
  for (const auto& p : q.pixels) {
    xmax = std::max(xmax, p.x());
    ymax = std::max(ymax, p.y());
  }
  const int gw = static_cast<int>(xmax / r) + 1, gh = static_cast<int>(ymax / r) + 1;
  std::vector<int> start(static_cast<size_t>(gw) * static_cast<size_t>(gh) + 1, 0);
  auto cell_of = [&](const Eigen::Vector2f& p) {
    const int cx = std::clamp(static_cast<int>(p.x() / r), 0, gw - 1);
    const int cy = std::clamp(static_cast<int>(p.y() / r), 0, gh - 1);
    return static_cast<size_t>(cy) * static_cast<size_t>(gw) + static_cast<size_t>(cx);
  };
  for (const auto& p : q.pixels) ++start[cell_of(p) + 1];
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<int> order(q.size()), fill(start.begin(), start.end() - 1);
  for (size_t i = 0; i < q.size(); ++i)
    order[static_cast<size_t>(fill[cell_of(q.pixels[i])]++)] = static_cast<int>(i);  // ascending
  std::vector<RowBest> rows(q.size());
  std::vector<ColBest> cols(t.size());
  const float r2 = r * r;
  for (int j = 0; j < bt.rows; ++j) {
    const Eigen::Vector2f& pj = predicted[static_cast<size_t>(j)];
    if (!pj.allFinite()) continue;
    const int cx0 = std::max(0, static_cast<int>(std::floor((pj.x() - r) / r)));
    const int cx1 = std::min(gw - 1, static_cast<int>(std::floor((pj.x() + r) / r)));
    const int cy0 = std::max(0, static_cast<int>(std::floor((pj.y() - r) / r)));
    const int cy1 = std::min(gh - 1, static_cast<int>(std::floor((pj.y() + r) / r)));
    for (int cy = cy0; cy <= cy1; ++cy)
      for (int cx = cx0; cx <= cx1; ++cx) {
        const size_t c =
            static_cast<size_t>(cy) * static_cast<size_t>(gw) + static_cast<size_t>(cx);
        for (int k = start[c]; k < start[c + 1]; ++k) {
          const int i = order[static_cast<size_t>(k)];
          if ((q.pixels[static_cast<size_t>(i)] - pj).squaredNorm() > r2) continue;
          const int d = Hamming<0>(bq.row(i), bt.row(j), bq.words);
          // Pairs arrive in no particular order: ties are broken on the index explicitly.
          RowBest& rb = rows[static_cast<size_t>(i)];
          if (d < rb.d1 || (d == rb.d1 && j < rb.i1)) {
            rb.d2 = rb.d1;
            rb.d1 = d;
            rb.i1 = j;
          } else if (d < rb.d2) {
            rb.d2 = d;
          }
          ColBest& cb = cols[static_cast<size_t>(j)];
          if (d < cb.d || (d == cb.d && i < cb.i)) cb = ColBest{d, i};
        }
      }
  }
  return SelectMatches(rows, cols, bq.rows, ratio, mutual);
}

SE3 FitRigid(const std::vector<Vec3>& a, const std::vector<Vec3>& b, const std::vector<int>& idx) {
  if (idx.size() < 3) return SE3();
  return FitPointSets(a, b, &idx, false).b_from_a;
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
    const Mat3 R = T.Rotation();
    const Vec3 t = T.Translation();
    std::vector<int> in;
    for (size_t i = 0; i < n; ++i)
      if ((R * a[i] + t - b[i]).squaredNorm() < t2) in.push_back(static_cast<int>(i));
    return in;
  };
  auto count_of = [&](const SE3& T) {
    const Mat3 R = T.Rotation();
    const Vec3 t = T.Translation();
    size_t count = 0;
    for (size_t i = 0; i < n; ++i) count += (R * a[i] + t - b[i]).squaredNorm() < t2;
    return count;
  };
  for (int it = 0; it < iterations; ++it) {
    int s[3];
    s[0] = static_cast<int>(next() % n);
    do s[1] = static_cast<int>(next() % n);
    while (s[1] == s[0]);
    do s[2] = static_cast<int>(next() % n);
    while (s[2] == s[0] || s[2] == s[1]);
    // Degenerate (nearly collinear) samples determine no rotation.
    const Vec3 e1 = a[static_cast<size_t>(s[1])] - a[static_cast<size_t>(s[0])];
    const Vec3 e2 = a[static_cast<size_t>(s[2])] - a[static_cast<size_t>(s[0])];
    if (e1.cross(e2).norm() < 1e-4) continue;
    const SE3 T = FitRigid(a, b, {s[0], s[1], s[2]});
    if (count_of(T) > best.inliers.size()) {
      best.inliers = inliers_of(T);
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
