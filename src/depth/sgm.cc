#include "nslslam/depth/sgm.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <thread>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "sgm_kernels.h"

namespace nsl::depth {

void SgmOptions::Validate() const {
  Require(std::isfinite(min_depth) && min_depth > 0, "min_depth must be positive, got ", min_depth);
  Require(std::isfinite(max_depth) && max_depth > min_depth,
          "max_depth must be larger than min_depth (", min_depth, "), got ", max_depth);
  Require(census_width >= 1 && census_width % 2 == 1 && census_width <= 15,
          "census_width must be odd and in [1, 15], got ", census_width);
  Require(census_height >= 1 && census_height % 2 == 1 && census_height <= 15,
          "census_height must be odd and in [1, 15], got ", census_height);
  const int bits = CensusBits();
  Require(bits >= 1 && bits <= 64, "census_width x census_height gives ", bits,
          " census bits; must be in [1, 64]");
  Require(p1 >= 0, "p1 must be >= 0, got ", p1);
  Require(p2 > p1, "p2 must be larger than p1 (", p1, "), got ", p2);
  Require(p2 + bits <= 255, "p2 must be <= ", 255 - bits, " (p2 + ", bits,
          " census bits must fit in 8 bits), got ", p2);
  Require(paths == 8 || paths == 4, "paths must be 8 or 4, got ", paths);
  Require(std::isfinite(uniqueness) && uniqueness >= 0 && uniqueness < 1,
          "uniqueness must be in [0, 1), got ", uniqueness);
  Require(lr_max_diff <= 64, "lr_max_diff must be <= 64 (negative = off), got ", lr_max_diff);
  Require(speckle_size >= 0, "speckle_size must be >= 0, got ", speckle_size);
  Require(std::isfinite(speckle_max_diff) && speckle_max_diff >= 0,
          "speckle_max_diff must be >= 0, got ", speckle_max_diff);
  Require(refine_width >= 1 && refine_width % 2 == 1 && refine_width <= 15,
          "refine_width must be odd and in [1, 15], got ", refine_width);
  Require(refine_height >= 1 && refine_height % 2 == 1 && refine_height <= 15,
          "refine_height must be odd and in [1, 15], got ", refine_height);
  Require(refine_width * refine_height >= 3, "refine_width x refine_height must cover ",
          "at least 3 pixels (3 unknowns), got ", refine_width, "x", refine_height);
  Require(refine_passes >= 1 && refine_passes <= 5, "refine_passes must be in [1, 5], got ",
          refine_passes);
  Require(std::isfinite(refine_min_fit) && refine_min_fit >= 0 && refine_min_fit < 1,
          "refine_min_fit must be in [0, 1), got ", refine_min_fit);
  Require(
      std::isfinite(refine_max_residual) && refine_max_residual >= 0 && refine_max_residual <= 255,
      "refine_max_residual must be in [0, 255] grey levels, got ", refine_max_residual);
  Require(smooth_radius >= 1 && smooth_radius <= 8, "smooth_radius must be in [1, 8], got ",
          smooth_radius);
  Require(smooth_step >= 1 && smooth_radius % smooth_step == 0,
          "smooth_step must be >= 1 and divide smooth_radius (", smooth_radius, "), got ",
          smooth_step);
  Require(std::isfinite(smooth_max_diff) && smooth_max_diff > 0,
          "smooth_max_diff must be positive (px), got ", smooth_max_diff);
  Require(std::isfinite(smooth_min_share) && smooth_min_share > 0 && smooth_min_share <= 1,
          "smooth_min_share must be in (0, 1], got ", smooth_min_share);
}

int SgmOptions::CensusBits() const {
  const int n = census_width * census_height - 1;
  return census == Census::kCentreSymmetric ? n / 2 : n;
}

DisparityRange DisparityRangeFor(const StereoGeometry& g, double min_depth, double max_depth,
                                 int image_width) {
  Require(std::isfinite(g.fx_b) && g.fx_b > 0,
          "disparity range: fx * baseline must be positive, got ", g.fx_b);
  Require(std::isfinite(g.cx_offset), "disparity range: cx_right - cx_left must be finite, got ",
          g.cx_offset);
  Require(min_depth > 0 && max_depth > min_depth, "disparity range: bad depth range [", min_depth,
          ", ", max_depth, "]");
  Require(image_width >= 32, "disparity range: image width ", image_width, " is below 32");
  const double d_near = g.Disparity(min_depth), d_far = g.Disparity(max_depth);
  // The matcher searches from d = 0 at the lowest and its winner-take-all drops the first
  // disparity of the range (the true one likely lies outside), so 1 px is the smallest disparity
  // it can report; a principal-point offset can push a whole depth range below that.
  Require(d_near > 1, "disparity range: depths ", min_depth, "..", max_depth,
          " m need disparities ", d_far, "..", d_near, " px (z = ", g.fx_b, " / (d + ", g.cx_offset,
          "), cx_right - cx_left = ", g.cx_offset,
          " px), but the matcher finds disparities above 1 px only, i.e. depths below ",
          g.Depth(1.0), " m: lower min_depth or check the cameras' cx");
  Require(d_far < image_width - 1, "disparity range: depths ", min_depth, "..", max_depth,
          " m need disparities ", d_far, "..", d_near, " px (cx_right - cx_left = ", g.cx_offset,
          " px), beyond the image width ", image_width,
          ": raise max_depth or check the cameras' cx");
  DisparityRange r;
  r.min = std::max(0, static_cast<int>(std::floor(d_far)));
  if (d_far < 0) {
    log::Warn("sgm: depths beyond ", g.fx_b / g.cx_offset, " m have disparities <= 0 (cx_right - ",
              "cx_left = ", g.cx_offset, " px), which the matcher does not search: the farthest ",
              "depth searched is ", g.Depth(1.0), " m, not ", max_depth, " m");
  }
  const int dmax = static_cast<int>(std::ceil(d_near));
  int count = (dmax - r.min + 1 + 31) / 32 * 32;
  const int limit = std::min(256, image_width / 32 * 32);
  if (count > limit) {
    log::Warn("sgm: disparity range ", r.min, "..", dmax, " clipped to ", limit,
              " disparities: nearest depth searched is ", g.Depth(r.min + limit - 1), " m");
    count = limit;
  }
  if (r.min + count > image_width) r.min = std::max(0, image_width - count);
  r.count = count;
  return r;
}

bool SgmKernelAvailable(const std::string& name) {
  if (name == "scalar" || name == "auto") return true;
  if (name == "sse2") return std::string(kernels::Sse2Kernels().name) == "sse2";
#if defined(__x86_64__) || defined(__i386__)
  if (name == "avx2") return kernels::Avx2Kernels() != nullptr && __builtin_cpu_supports("avx2");
  if (name == "avx512")
    return kernels::Avx512Kernels() != nullptr && SgmKernelAvailable("avx2") &&
           __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw");
#endif
  return false;
}

std::string SgmKernelName() {
  if (SgmKernelAvailable("avx512")) return "avx512";
  if (SgmKernelAvailable("avx2")) return "avx2";
  return kernels::Sse2Kernels().name;
}

namespace {

// A 64-byte aligned byte buffer with 64 readable bytes before and after, zeroed when sized.
// Large ones (the cost volume and the row slots: hundreds of MB at 848x480 with 224 disparities)
// ask Linux for transparent huge pages, which turns the first frame's page faults from about a
// hundred thousand into a few hundred.
class Buffer {
 public:
  void Resize(size_t bytes) {
    if (bytes == size_) return;
    constexpr size_t kHuge = size_t{2} << 20;
    const size_t total = bytes + 192;
    storage_.reset();
    if (bytes >= 4 * kHuge) {
      const size_t rounded = (total + kHuge - 1) / kHuge * kHuge;
      storage_.reset(static_cast<uint8_t*>(std::aligned_alloc(kHuge, rounded)));
#if defined(__linux__)
      if (storage_) madvise(storage_.get(), rounded, MADV_HUGEPAGE);
#endif
    } else {
      storage_.reset(static_cast<uint8_t*>(std::aligned_alloc(64, (total + 63) / 64 * 64)));
    }
    Require(storage_ != nullptr, "sgm: out of memory allocating ", bytes, " bytes");
    data_ = storage_.get() + 64;
    std::memset(data_ - 64, 0, bytes + 128);
    size_ = bytes;
  }
  uint8_t* data() { return data_; }
  template <typename T>
  T* as() {
    return reinterpret_cast<T*>(static_cast<void*>(data_));
  }

 private:
  struct Free {
    void operator()(uint8_t* p) const { std::free(p); }
  };
  std::unique_ptr<uint8_t, Free> storage_;
  uint8_t* data_ = nullptr;
  size_t size_ = 0;
};

const kernels::Kernels& PickKernels(const std::string& name) {
  if (name == "scalar") return kernels::ScalarKernels();
  if (name == "sse2") return kernels::Sse2Kernels();
  if (name == "avx2" || name == "avx512")
    Require(SgmKernelAvailable(name), "sgm: the ", name,
            " kernels are not available on this CPU/build");
  else
    Require(name == "auto", "sgm: unknown kernel '", name, "' (auto, avx512, avx2, sse2, scalar)");
  const std::string pick = name == "auto" ? SgmKernelName() : name;
  if (pick == "avx512") return *kernels::Avx512Kernels();
  if (pick == "avx2") return *kernels::Avx2Kernels();
  return kernels::Sse2Kernels();
}

}  // namespace

struct SgmMatcher::Impl {
  const kernels::Kernels* k = nullptr;
  int width = 0, height = 0, count = 0, dmin = -1;
  int rx = 0, ry = 0, bits = 0, planes = 0, plane_stride = 0;
  std::vector<int> off_a, off_b, off_a_flip, off_b_flip;  // flip: for the mirrored right image
  Buffer pad_left, pad_right;
  // Census codes as nibble planes (see kernels::Kernels::cost_row), per row 4 * planes of
  // plane_stride bytes: first the right image's (reversed: entry j = width - 1 - x, zero for
  // j >= width), then the left image's (4 * nibble).
  Buffer census_planes;
  Buffer pass_mem[2][9];
  kernels::PassBuffers pass[2];
  Buffer cost_volume;  // height * width * count: a row is computed by the pass there first
  Buffer slots;        // height * width * count uint16: the first pass's sums per row
  std::unique_ptr<std::atomic<int>[]> claim;
  std::unique_ptr<std::atomic<bool>[]> ready;
  std::vector<uint16_t> wta_scratch[2];
  // Speckle removal: labels[p] = 1 + the seed pixel of p's region inside its band (0 = not yet
  // visited); queue: per band, the pixels of the regions that touch a band boundary, then a BFS
  // queue; parent / region_size: union-find over the seeds of those regions.
  std::vector<int> labels, queue, parent, region_size;
  std::vector<int> queue_x;  // the column of queue[i] while it is a BFS queue
  struct Deferred {
    int seed, begin, end;  // the region's pixels are queue[begin, end)
  };
  std::vector<std::vector<Deferred>> deferred;  // per band
  std::vector<int> band_rows;                   // band i: rows [band_rows[i], band_rows[i + 1])
  bool bands_labelled = false;  // Match: the passes labelled their bands, JoinBands is left
  void SizeSpeckles(size_t npx, size_t bands) {
    labels.resize(npx);
    queue.resize(npx);
    queue_x.resize(npx);
    parent.resize(npx);
    region_size.resize(npx);
    if (deferred.size() < bands) deferred.resize(bands);
  }

  int Find(int a) {
    while (parent[a] != a) {
      parent[a] = parent[parent[a]];
      a = parent[a];
    }
    return a;
  }

  // Refine: both images as floats, rows of width + 2 kFloatPad floats, kFloatPad zeros each side.
  static constexpr int kFloatPad = 32;
  std::vector<float> fleft, fright;
  std::vector<float> fsmooth;  // Smooth: a copy of the disparities, padded the same way

  int stride = 0;         // padded image rows: width + 2 rx
  Buffer pass_pad[2][2];  // fused decode: per pass, padded copies of both images
  // Image row clamp(y) of both images as padded rows dl / dr (the right one mirrored left to
  // right, so that its census planes come out in the reversed order the cost kernel reads).
  void PadRow(const ImageU8& left, const ImageU8& right, int y, uint8_t* dl, uint8_t* dr) const {
    const int w = width;
    const uint8_t* s = left.row(std::clamp(y, 0, height - 1));
    std::memset(dl, s[0], static_cast<size_t>(rx));
    std::memcpy(dl + rx, s, static_cast<size_t>(w));
    std::memset(dl + rx + w, s[w - 1], static_cast<size_t>(rx));
    const uint8_t* r = right.row(std::clamp(y, 0, height - 1));
    std::memset(dr, r[w - 1], static_cast<size_t>(rx));
    for (int x = 0; x < w; ++x) dr[rx + x] = r[w - 1 - x];
    std::memset(dr + rx + w, r[0], static_cast<size_t>(rx));
  }
  // The census planes of image row y; cl / cr point at (0, y) of the padded images.
  void CensusAt(size_t y, const uint8_t* cl, const uint8_t* cr) {
    const size_t ps = static_cast<size_t>(plane_stride);
    k->census_row(cl, width, off_a.data(), off_b.data(), bits, true, LeftPlanes(y), ps);
    k->census_row(cr, width, off_a_flip.data(), off_b_flip.data(), bits, false, RightPlanes(y), ps);
  }

  uint8_t* RightPlanes(size_t y) {
    return census_planes.data() + y * 4 * static_cast<size_t>(planes) * plane_stride;
  }
  uint8_t* LeftPlanes(size_t y) {
    return RightPlanes(y) + 2 * static_cast<size_t>(planes) * plane_stride;
  }

  kernels::Params KernelParams(const SgmOptions& o) const {
    kernels::Params p;
    p.width = width;
    p.height = height;
    p.count = count;
    p.dmin = dmin;
    p.bits = bits;
    p.planes = planes;
    p.plane_stride = plane_stride;
    p.p1 = o.p1;
    p.p2 = o.p2;
    p.eight_paths = o.paths == 8;
    return p;
  }

  void SetUpCensus(const SgmOptions& o) {
    rx = o.census_width / 2;
    ry = o.census_height / 2;
    bits = o.CensusBits();
    planes = (bits + 7) / 8;
  }
  void OffsetsFor(const SgmOptions& o, int row_stride) {
    off_a.clear();
    off_b.clear();
    off_a_flip.clear();
    off_b_flip.clear();
    std::vector<int> window, mirrored;
    for (int dy = -ry; dy <= ry; ++dy)
      for (int dx = -rx; dx <= rx; ++dx)
        if (dx != 0 || dy != 0) {
          window.push_back(dy * row_stride + dx);
          mirrored.push_back(dy * row_stride - dx);
        }
    if (o.census == Census::kFull) {
      off_a = window;
      off_b.assign(window.size(), 0);
      off_a_flip = mirrored;
      off_b_flip.assign(window.size(), 0);
    } else {
      // Centre-symmetric pairs: the first half of the raster order against its mirror.
      for (size_t i = 0; i < window.size() / 2; ++i) {
        off_a.push_back(window[i]);
        off_b.push_back(-window[i]);
        off_a_flip.push_back(mirrored[i]);
        off_b_flip.push_back(-mirrored[i]);
      }
    }
  }
};

SgmMatcher::SgmMatcher(const SgmOptions& options, ThreadPool& pool, const std::string& kernel)
    : options_(options), pool_(pool), impl_(std::make_unique<Impl>()) {
  options_.Validate();
  impl_->k = &PickKernels(kernel);
  impl_->SetUpCensus(options_);
}

SgmMatcher::~SgmMatcher() = default;

const std::string& SgmMatcher::kernel() const {
  static const std::string names[] = {"scalar", "sse2", "avx2", "avx512"};
  const std::string n = impl_->k->name;
  return n == "avx512" ? names[3] : n == "avx2" ? names[2] : n == "sse2" ? names[1] : names[0];
}

void SgmMatcher::SizeFor(const ImageU8& left, const ImageU8& right) {
  Impl& m = *impl_;
  Require(!left.empty() && left.SameSize(right), "sgm: left (", left.width(), "x", left.height(),
          ") and right (", right.width(), "x", right.height(), ") images must have one size");
  const int w = left.width(), h = left.height();
  Require(w >= 32 && h >= 2, "sgm: image ", w, "x", h, " is too small (at least 32x2)");
  if (w != m.width || h != m.height) {
    m.width = w;
    m.height = h;
    m.count = 0;  // forces the aggregation buffers to be resized
    m.stride = w + 2 * m.rx;
    m.plane_stride = (2 * w + 32 + 63) / 64 * 64;  // >= width + dmin + count + 32
    m.census_planes.Resize(static_cast<size_t>(h) * 4 * m.planes * m.plane_stride);
    m.OffsetsFor(options_, m.stride);
  }
}

void SgmMatcher::Census(const ImageU8& left, const ImageU8& right) {
  Impl& m = *impl_;
  SizeFor(left, right);
  const int h = m.height, stride = m.stride;
  // One task per thread, each on a band of rows with a private border-replicated copy of the
  // rows it reads (the band plus ry rows either side): one pass over the pool, no barrier
  // between the copies and the census.
  const int tasks = std::max(1, std::min(pool_.size(), h / 8));
  const int band_rows = (h + tasks - 1) / tasks + 2 * m.ry;
  const size_t pad_bytes = static_cast<size_t>(stride) * band_rows * tasks;
  m.pad_left.Resize(pad_bytes);
  m.pad_right.Resize(pad_bytes);
  pool_.ParallelFor(
      static_cast<size_t>(tasks),
      [&](size_t b, size_t e) {
        for (size_t t = b; t < e; ++t) {
          const int y0 = static_cast<int>(static_cast<int64_t>(h) * t / tasks);
          const int y1 = static_cast<int>(static_cast<int64_t>(h) * (t + 1) / tasks);
          uint8_t* pl = m.pad_left.data() + static_cast<size_t>(stride) * band_rows * t;
          uint8_t* pr = m.pad_right.data() + static_cast<size_t>(stride) * band_rows * t;
          // Local row i holds image row clamp(y0 - ry + i).
          for (int i = 0; i < y1 - y0 + 2 * m.ry; ++i)
            m.PadRow(left, right, y0 - m.ry + i, pl + static_cast<size_t>(i) * stride,
                     pr + static_cast<size_t>(i) * stride);
          for (int y = y0; y < y1; ++y) {
            const size_t at = static_cast<size_t>(y - y0 + m.ry) * stride + m.rx;
            m.CensusAt(static_cast<size_t>(y), pl + at, pr + at);
          }
        }
      },
      1);
}

void SgmMatcher::CostOnly(const DisparityRange& range) {
  Impl& m = *impl_;
  Prepare(range);
  const kernels::Params p = m.KernelParams(options_);
  const size_t wn = static_cast<size_t>(m.width) * m.count;
  pool_.ParallelFor(
      static_cast<size_t>(m.height),
      [&](size_t b, size_t e) {
        std::vector<uint8_t> scratch(wn);  // benchmark helper only: not the decode path
        uint8_t* cost = scratch.data();
        for (size_t y = b; y < e; ++y) m.k->cost_row(p, m.LeftPlanes(y), m.RightPlanes(y), cost);
      },
      8);
}

void SgmMatcher::Prepare(const DisparityRange& range) {
  Impl& m = *impl_;
  const int w = m.width, h = m.height;
  Require(w > 0, "sgm: Aggregate before Census");
  Require(range.count >= 32 && range.count % 32 == 0 && range.count <= 256 && range.min >= 0,
          "sgm: disparity count must be a multiple of 32 in [32, 256] and min >= 0, got ",
          range.min, " + ", range.count);
  Require(range.min + range.count <= w, "sgm: disparities ", range.min, " + ", range.count,
          " exceed the image width ", w);
  const int count = range.count;
  const size_t n = static_cast<size_t>(count), wn = static_cast<size_t>(w) * n;
  if (count != m.count || range.min != m.dmin) {
    const bool realloc = count != m.count;
    m.count = count;
    m.dmin = range.min;
    if (realloc) {
      for (int t = 0; t < 2; ++t) {
        Buffer* mem = m.pass_mem[t];
        kernels::PassBuffers& p = m.pass[t];
        // Row buffers with a zero guard pixel at x = -1 and x = w (never written).
        const size_t gn = wn + 2 * n, gw = static_cast<size_t>(w) + 2;
        mem[1].Resize(2 * gn);
        p.v[0] = mem[1].data() + n;
        p.v[1] = mem[1].data() + gn + n;
        mem[2].Resize(2 * gn);
        p.d_back[0] = mem[2].data() + n;
        p.d_back[1] = mem[2].data() + gn + n;
        mem[3].Resize(gn);
        p.d_ahead = mem[3].data() + n;
        mem[4].Resize(5 * gw);
        p.vmin[0] = mem[4].data() + 1;
        p.vmin[1] = mem[4].data() + gw + 1;
        p.dbmin[0] = mem[4].data() + 2 * gw + 1;
        p.dbmin[1] = mem[4].data() + 3 * gw + 1;
        p.damin = mem[4].data() + 4 * gw + 1;
        mem[7].Resize(wn * sizeof(uint16_t));
        p.sum = mem[7].as<uint16_t>();
        mem[8].Resize(wn * sizeof(uint16_t));  // the second row of a pair
        m.wta_scratch[t].assign(4 * static_cast<size_t>(w) + 3 * n + 64, 0);
      }
      m.cost_volume.Resize(static_cast<size_t>(h) * wn);
      m.slots.Resize(static_cast<size_t>(h) * wn * sizeof(uint16_t));
      m.claim.reset(new std::atomic<int>[static_cast<size_t>(h)]);
      m.ready.reset(new std::atomic<bool>[static_cast<size_t>(h)]);
    }
  }
}

void SgmMatcher::Aggregate(const DisparityRange& range, SgmResult* out) {
  AggregateRows(range, out, nullptr, nullptr);
}

void SgmMatcher::AggregateRows(const DisparityRange& range, SgmResult* out, const ImageU8* left,
                               const ImageU8* right) {
  Impl& m = *impl_;
  Prepare(range);
  const int w = m.width, h = m.height, count = m.count;
  const size_t wn = static_cast<size_t>(w) * count;
  const kernels::Params p = m.KernelParams(options_);
  kernels::WtaParams wp;
  wp.width = w;
  wp.count = count;
  wp.dmin = range.min;
  wp.uniqueness = options_.uniqueness;
  wp.lr_max_diff = options_.lr_max_diff;
  wp.subpixel = options_.subpixel;

  if (!out->disparity.SameSize(w, h)) {
    out->disparity.Reset(w, h, 0.0f);
    out->confidence.Reset(w, h, 0.0f);
    out->raw.Reset(w, h, 0);
  }
  if (keep_volume_) volume_debug_.assign(static_cast<size_t>(h) * wn, 0);
  for (int y = 0; y < h; ++y) {
    m.claim[y].store(0, std::memory_order_relaxed);
    m.ready[y].store(false, std::memory_order_relaxed);
  }
  // Rows are claimed before they are aggregated: the pass that claims a row first computes its
  // matching costs into the shared cost volume and writes its sums straight into the row's slot;
  // the second one waits until the slot is complete (only ever where the two passes meet),
  // aggregates its paths (reading the costs) plus the slot into its own row buffer and finishes
  // the row. Neither pass waits for the other to reach a row, so one thread running both passes
  // in turn is also correct.
  // With the images (the fused decode), a pass also computes the census of the rows it claims
  // first, from padded copies of its own that it extends as it goes.
  // It also labels the speckle regions of the rows it finished (they are contiguous: the end
  // of its traversal), leaving PostProcess the join of the two bands.
  const bool fused = left != nullptr;
  const bool speckles = fused && options_.speckle_size > 0;
  const int ph = h + 2 * m.ry;
  if (fused)
    for (auto& pads : m.pass_pad)
      for (Buffer& pad : pads) pad.Resize(static_cast<size_t>(m.stride) * ph);
  if (speckles) m.SizeSpeckles(static_cast<size_t>(w) * h, 2);
  int finished[2] = {0, 0};  // rows finished by each pass
  auto run_pass = [&](int t) {
    kernels::PassBuffers bufs = m.pass[t];
    uint16_t* const own_sum[2] = {m.pass[t].sum, m.pass_mem[t][8].as<uint16_t>()};
    const bool down = t == 0;
    uint8_t* pl = m.pass_pad[t][0].data();
    uint8_t* pr = m.pass_pad[t][1].data();
    int next_pad = down ? 0 : ph - 1;  // the next padded row to fill
    auto row_of = [&](int i) { return down ? i : h - 1 - i; };
    auto slot_of = [&](int y) { return m.slots.as<uint16_t>() + static_cast<size_t>(y) * wn; };
    auto claim = [&](int y) { return m.claim[y].fetch_add(1, std::memory_order_acq_rel) == 0; };
    // A row claimed first: its census (fused decode) before its costs are computed.
    auto census_for = [&](int y) {
      if (!fused) return;
      // Padded rows y .. y + 2 ry (image rows y - ry .. y + ry) are needed.
      for (; down ? next_pad <= y + 2 * m.ry : next_pad >= y; next_pad += down ? 1 : -1) {
        const size_t o = static_cast<size_t>(next_pad) * m.stride;
        m.PadRow(*left, *right, next_pad - m.ry, pl + o, pr + o);
      }
      const size_t at = static_cast<size_t>(y + m.ry) * m.stride + m.rx;
      m.CensusAt(static_cast<size_t>(y), pl + at, pr + at);
    };
    // Only where the passes meet can the slot of a row claimed second still be in the making.
    auto wait_for = [&](int y) {
      while (!m.ready[y].load(std::memory_order_acquire)) std::this_thread::yield();
    };
    // A row claimed second: its sums are complete in own, which finishes it.
    auto finish = [&](int y, uint16_t* own) {
      if (keep_volume_)
        std::memcpy(volume_debug_.data() + static_cast<size_t>(y) * wn, own, wn * sizeof(uint16_t));
      m.k->wta_row(wp, own, m.wta_scratch[t].data(), out->disparity.row(y), out->confidence.row(y),
                   out->raw.row(y));
      ++finished[t];
    };
    auto single = [&](int i, int y, bool first) {
      uint16_t* slot = slot_of(y);
      bufs.sum = first ? slot : own_sum[0];
      bufs.cost = m.cost_volume.data() + static_cast<size_t>(y) * wn;
      const uint8_t* lp = m.LeftPlanes(static_cast<size_t>(y));
      const uint8_t* rp = m.RightPlanes(static_cast<size_t>(y));
      if (first) {
        census_for(y);
        m.k->pass_row(p, lp, rp, true, down ? 1 : -1, i == 0, i & 1, nullptr, bufs);
        m.ready[y].store(true, std::memory_order_release);
        return;
      }
      wait_for(y);
      m.k->pass_row(p, lp, rp, false, down ? 1 : -1, i == 0, i & 1, slot, bufs);
      finish(y, own_sum[0]);
    };
    // Rows are claimed in the pass's order (so neither pass can wait for a row that the other
    // one only reaches after a row it waits for); two consecutive rows with the same claim go
    // through the kernel as a pair.
    int i = 0;
    for (; i < h && i < 1; ++i) single(i, row_of(i), claim(row_of(i)));
    for (; i + 1 < h; i += 2) {
      const int y0 = row_of(i), y1 = row_of(i + 1);
      const bool first0 = claim(y0), first1 = claim(y1);
      if (first0 != first1) {
        single(i, y0, first0);
        single(i + 1, y1, first1);
        continue;
      }
      kernels::PairRow rows[2];
      const int ys[2] = {y0, y1};
      for (int r = 0; r < 2; ++r) {
        rows[r].left_planes = m.LeftPlanes(static_cast<size_t>(ys[r]));
        rows[r].right_planes = m.RightPlanes(static_cast<size_t>(ys[r]));
        rows[r].cost = m.cost_volume.data() + static_cast<size_t>(ys[r]) * wn;
        rows[r].sum = first0 ? slot_of(ys[r]) : own_sum[r];
        rows[r].add_from = first0 ? nullptr : slot_of(ys[r]);
        if (first0) {
          census_for(ys[r]);
        } else {
          wait_for(ys[r]);
        }
      }
      m.k->pass_pair(p, first0, down ? 1 : -1, i & 1, rows, bufs);
      for (int r = 0; r < 2; ++r) {
        if (first0) {
          m.ready[ys[r]].store(true, std::memory_order_release);
        } else {
          finish(ys[r], own_sum[r]);
        }
      }
    }
    for (; i < h; ++i) single(i, row_of(i), claim(row_of(i)));
    // Band 0: the rows the bottom-up pass finished (the top ones), band 1: the top-down pass's.
    if (speckles)
      LabelBand(down ? 1 : 0, down ? h - finished[t] : 0, down ? h : finished[t], w, h,
                out->disparity.data(), out->confidence.data());
  };
  pool_.ParallelFor(
      2,
      [&](size_t b, size_t e) {
        for (size_t t = b; t < e; ++t) run_pass(static_cast<int>(t));
      },
      1);
  m.bands_labelled = speckles;
  if (speckles) m.band_rows = {0, finished[1], h};
}

// Connected regions (4-neighbours closer than speckle_max_diff) smaller than speckle_size are
// removed. The rows are cut into one band per thread; each band labels its regions by a BFS that
// stays inside the band and removes the small ones that touch no band boundary at once; the
// regions that touch a boundary are joined across it (union-find, summing their sizes) and
// removed afterwards when the joined region is small. The regions, and so the result, are those
// of one BFS over the whole image.
void SgmMatcher::RemoveSpeckles(int w, int h, float* disp, float* conf) {
  Impl& m = *impl_;
  const int bands = std::max(1, std::min(pool_.size(), h / 16));
  m.SizeSpeckles(static_cast<size_t>(w) * h, static_cast<size_t>(bands));
  m.band_rows.assign(static_cast<size_t>(bands) + 1, 0);
  for (int band = 0; band <= bands; ++band)
    m.band_rows[band] = static_cast<int>(static_cast<int64_t>(h) * band / bands);
  pool_.ParallelFor(
      static_cast<size_t>(bands),
      [&](size_t b, size_t e) {
        for (size_t band = b; band < e; ++band)
          LabelBand(static_cast<int>(band), m.band_rows[band], m.band_rows[band + 1], w, h, disp,
                    conf);
      },
      1);
  JoinBands(w, disp, conf);
}

void SgmMatcher::LabelBand(int band, int y0, int y1, int w, int h, float* disp, float* conf) {
  Impl& m = *impl_;
  const float md = static_cast<float>(options_.speckle_max_diff);
  const int min_size = options_.speckle_size;
  const int p0 = y0 * w, p1 = y1 * w;
  std::fill(m.labels.begin() + p0, m.labels.begin() + p1, 0);
  std::vector<Impl::Deferred>& deferred = m.deferred[static_cast<size_t>(band)];
  deferred.clear();
  int* queue = m.queue.data();
  int* labels = m.labels.data();
  int* queue_x = m.queue_x.data();
  int kept = p0;  // queue[p0, kept): pixels of boundary regions
  const int first_edge = y0 > 0 ? p0 + w : p0, last_edge = y1 < h ? p1 - w : p1;
  for (int s = p0; s < p1; ++s) {
    if (disp[s] <= 0.0f || labels[s] != 0) continue;
    int head = kept, tail = kept;
    queue_x[tail] = (s - p0) % w;
    queue[tail++] = s;
    labels[s] = s + 1;
    bool boundary = false;
    while (head < tail) {
      const int x = queue_x[head];
      const int q = queue[head++];
      const float dq = disp[q];
      boundary |= q < first_edge || q >= last_edge;
      auto visit = [&](int nq, int nx) {
        if (labels[nq] != 0 || disp[nq] <= 0.0f || std::fabs(disp[nq] - dq) > md) return;
        labels[nq] = s + 1;
        queue_x[tail] = nx;
        queue[tail++] = nq;
      };
      if (x > 0) visit(q - 1, x - 1);
      if (x + 1 < w) visit(q + 1, x + 1);
      if (q - w >= p0) visit(q - w, x);
      if (q + w < p1) visit(q + w, x);
    }
    if (boundary) {
      m.parent[s] = s;
      m.region_size[s] = tail - kept;
      deferred.push_back({s, kept, tail});
      kept = tail;
    } else if (tail - kept < min_size) {
      for (int i = kept; i < tail; ++i) {
        disp[queue[i]] = 0.0f;
        conf[queue[i]] = 0.0f;
      }
    }
  }
}

void SgmMatcher::JoinBands(int w, float* disp, float* conf) {
  Impl& m = *impl_;
  const float md = static_cast<float>(options_.speckle_max_diff);
  const size_t bands = m.band_rows.size() - 1;
  for (size_t band = 1; band < bands; ++band) {
    const int y0 = m.band_rows[band];
    if (y0 == m.band_rows[band - 1] || y0 == m.band_rows[band + 1]) continue;  // an empty band
    for (int x = 0; x < w; ++x) {
      const int a = (y0 - 1) * w + x, b = y0 * w + x;
      if (disp[a] <= 0.0f || disp[b] <= 0.0f || std::fabs(disp[a] - disp[b]) > md) continue;
      const int ra = m.Find(m.labels[a] - 1), rb = m.Find(m.labels[b] - 1);
      if (ra == rb) continue;
      m.parent[rb] = ra;
      m.region_size[ra] += m.region_size[rb];
    }
  }
  for (size_t band = 0; band < bands; ++band)
    for (const Impl::Deferred& d : m.deferred[band]) {
      if (m.region_size[m.Find(d.seed)] >= options_.speckle_size) continue;
      for (int i = d.begin; i < d.end; ++i) {
        disp[m.queue[i]] = 0.0f;
        conf[m.queue[i]] = 0.0f;
      }
    }
}

void SgmMatcher::Refine(const ImageU8& left, const ImageU8& right, SgmResult* out) {
  Impl& m = *impl_;
  const int w = left.width(), h = left.height();
  Require(right.SameSize(w, h) && out->disparity.SameSize(w, h) && out->confidence.SameSize(w, h),
          "sgm: Refine needs images and a result of one size");
  const int pad = Impl::kFloatPad;
  const int stride = w + 2 * pad;
  const size_t n = static_cast<size_t>(stride) * h;
  if (m.fleft.size() != n) {  // the pads stay zero: only the rows' pixels are written
    m.fleft.assign(n, 0.0f);
    m.fright.assign(n, 0.0f);
  }
  kernels::RefineParams rp;
  rp.width = w;
  rp.height = h;
  rp.stride = stride;
  rp.rx = options_.refine_width / 2;
  rp.ry = options_.refine_height / 2;
  rp.passes = options_.refine_passes;
  rp.min_fit = options_.refine_min_fit;
  rp.max_residual = options_.refine_max_residual;
  rp.wide_rx = RefineWideRadius(rp.rx);
  rp.wide_ry = RefineWideRadius(rp.ry);
  // The wide window must stand out from the flat one: twice its residual bound in contrast.
  rp.wide_min_variance = 4.0 * rp.max_residual * rp.max_residual;
  const int ry = rp.ry;
  pool_.ParallelFor(
      static_cast<size_t>(h),
      [&](size_t b, size_t e) {
        for (size_t y = b; y < e; ++y) {
          float* fl = m.fleft.data() + y * static_cast<size_t>(stride) + pad;
          float* fr = m.fright.data() + y * static_cast<size_t>(stride) + pad;
          const uint8_t* l = left.row(static_cast<int>(y));
          const uint8_t* r = right.row(static_cast<int>(y));
          for (int x = 0; x < w; ++x) {
            fl[x] = l[x];
            fr[x] = r[x];
          }
        }
      },
      32);
  std::atomic<int> rejected{0}, kept{0};
  const float* fl0 = m.fleft.data() + pad;
  const float* fr0 = m.fright.data() + pad;
  pool_.ParallelFor(
      static_cast<size_t>(std::max(0, h - 2 * ry)),
      [&](size_t b, size_t e) {
        kernels::RefineCounts local;
        for (size_t i = b; i < e; ++i) {
          const int y = static_cast<int>(i) + ry;
          const kernels::RefineCounts c =
              m.k->refine_row(rp, fl0, fr0, y, out->disparity.row(y), out->confidence.row(y));
          local.rejected += c.rejected;
          local.kept += c.kept;
        }
        rejected.fetch_add(local.rejected, std::memory_order_relaxed);
        kept.fetch_add(local.kept, std::memory_order_relaxed);
      },
      16);
  out->refine_rejected = rejected.load();
  out->refine_kept = kept.load();
}

void SgmMatcher::Smooth(SgmResult* out) {
  Impl& m = *impl_;
  const int w = out->disparity.width(), h = out->disparity.height();
  const int pad = Impl::kFloatPad;  // >= radius (8) + 16 lanes
  const int stride = w + 2 * pad;
  const size_t n = static_cast<size_t>(stride) * h;
  if (m.fsmooth.size() != n) m.fsmooth.assign(n, 0.0f);  // the pads stay zero
  kernels::SmoothParams sp;
  sp.width = w;
  sp.height = h;
  sp.stride = stride;
  sp.radius = options_.smooth_radius;
  sp.step = options_.smooth_step;
  sp.max_diff = static_cast<float>(options_.smooth_max_diff);
  const int k = sp.radius / sp.step;
  sp.min_count = static_cast<int>(std::ceil(options_.smooth_min_share * (2 * k + 1) * (2 * k + 1)));
  float* copy0 = m.fsmooth.data() + pad;
  pool_.ParallelFor(
      static_cast<size_t>(h),
      [&](size_t b, size_t e) {
        for (size_t y = b; y < e; ++y)
          std::memcpy(copy0 + y * static_cast<size_t>(stride),
                      out->disparity.row(static_cast<int>(y)),
                      sizeof(float) * static_cast<size_t>(w));
      },
      32);
  pool_.ParallelFor(
      static_cast<size_t>(h),
      [&](size_t b, size_t e) {
        for (size_t y = b; y < e; ++y)
          m.k->smooth_row(sp, copy0, static_cast<int>(y), out->disparity.row(static_cast<int>(y)));
      },
      16);
}

void SgmMatcher::PostProcess(const DisparityRange& range, SgmResult* out, const ImageU8* left,
                             const ImageU8* right) {
  (void)range;
  const int w = out->disparity.width(), h = out->disparity.height();
  float* disp = out->disparity.data();
  float* conf = out->confidence.data();
  if (options_.speckle_size > 0) {
    if (impl_->bands_labelled) {
      JoinBands(w, disp, conf);
    } else {
      RemoveSpeckles(w, h, disp, conf);
    }
  }
  impl_->bands_labelled = false;
  out->refine_rejected = 0;
  out->refine_kept = 0;
  if (options_.refine && left != nullptr && right != nullptr) Refine(*left, *right, out);
  if (options_.smooth) Smooth(out);
  if (options_.hole_filling) {
    // Bounded invalid runs along rows take the farther (smaller) of the two bounding disparities.
    for (int y = 0; y < h; ++y) {
      float* d = out->disparity.row(y);
      int last = -1;
      for (int x = 0; x < w; ++x) {
        if (d[x] <= 0.0f) continue;
        if (last >= 0 && x - last > 1) {
          const float f = std::min(d[last], d[x]);
          for (int i = last + 1; i < x; ++i) d[i] = f;
        }
        last = x;
      }
    }
  }
}

void SgmMatcher::Match(const ImageU8& left, const ImageU8& right, const DisparityRange& range,
                       SgmResult* out) {
  Stopwatch stage;
  SizeFor(left, right);
  out->ms_census = stage.Ms();
  stage.Restart();
  AggregateRows(range, out, &left, &right);  // the census runs inside, per row
  out->ms_aggregate = stage.Ms();
  stage.Restart();
  PostProcess(range, out, &left, &right);
  out->ms_post = stage.Ms();
}

}  // namespace nsl::depth
