// The OpenCV peer for the depth benchmarks (not part of nslslam; only this tool and bench_sgm link
// OpenCV's calib3d).
//
//   sgm_peer sgbm-depth --sequence DIR --out DIR --mode 3way|sgbm|hh [--frames N] [--threads 2]
//       cv::StereoSGBM depth PNGs for a structured-light sequence, over the same disparity range
//       as nslslam's SGM (depth.sgm defaults 0.2..10 m), registered like ours; JSON on stdout.
//   sgm_peer stereo --data DIR [--threads 2]
//       passive-stereo sanity check on DIR = ../shared/data/stereo (KITTI 2015 000046_10,
//       FlyingThings3D A-0032-0006 left): end-point error and bad-3px for ours and OpenCV's modes.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <string>

#include "nslslam/depth/decoder.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/pfm.h"
#include "nslslam/io/sequence.h"

namespace fs = std::filesystem;
using namespace nsl;

namespace {

using Clock = std::chrono::steady_clock;

std::map<std::string, std::string> ParseArgs(int argc, char** argv, int first) {
  std::map<std::string, std::string> a;
  for (int i = first; i + 1 < argc; i += 2) a[argv[i]] = argv[i + 1];
  return a;
}

int Mode(const std::string& m) {
  if (m == "3way") return cv::StereoSGBM::MODE_SGBM_3WAY;
  if (m == "sgbm") return cv::StereoSGBM::MODE_SGBM;
  if (m == "hh") return cv::StereoSGBM::MODE_HH;
  Fail("--mode must be 3way, sgbm or hh, got '", m, "'");
}

// The parameters used for OpenCV everywhere (bench_sgm too): 5x5 blocks, the documented P1/P2
// recipe, left-right check 1 px, uniqueness 10 %, speckle window 100 px / range 2.
cv::Ptr<cv::StereoSGBM> MakeSgbm(int min_disp, int count, int mode) {
  const int b = 5;
  return cv::StereoSGBM::create(min_disp, count, b, 8 * b * b, 32 * b * b, 1, 63, 10, 100, 2, mode);
}

// OpenCV's fixed-point disparity (x16) -> float px, 0 = invalid.
ImageF32 ToFloat(const cv::Mat& d16, int min_disp) {
  ImageF32 out(d16.cols, d16.rows, 0.0f);
  for (int y = 0; y < d16.rows; ++y)
    for (int x = 0; x < d16.cols; ++x) {
      const int v = d16.at<int16_t>(y, x);
      if (v >= min_disp * 16 && v > 0) out(x, y) = v / 16.0f;
    }
  return out;
}

cv::Mat Wrap(const ImageU8& im) {
  return cv::Mat(im.height(), im.width(), CV_8UC1, const_cast<uint8_t*>(im.data()));
}

int SgbmDepth(const std::map<std::string, std::string>& a) {
  const std::string seq_dir = a.at("--sequence"), out = a.at("--out");
  const int mode = Mode(a.at("--mode"));
  const int frames = a.count("--frames") ? std::stoi(a.at("--frames")) : 0;
  cv::setNumThreads(a.count("--threads") ? std::stoi(a.at("--threads")) : 2);
  const io::Sequence seq = io::OpenSequence(seq_dir);
  const depth::StereoGeometry geometry = depth::RectifiedGeometry(seq.rig);
  const depth::SgmOptions so;
  const depth::DisparityRange r =
      depth::DisparityRangeFor(geometry, so.min_depth, so.max_depth, seq.rig.ir_left.width);
  auto sgbm = MakeSgbm(r.min, r.count, mode);
  fs::create_directories(out);
  const bool stereo = seq.rig.mode == SlMode::kStereo;
  const int n = frames > 0 ? std::min(frames, seq.size()) : seq.size();
  double ms = 0, valid = 0, pixels = 0;
  cv::Mat d16;
  DepthImage z, z_rgb;
  for (int i = 0; i < n; ++i) {
    const io::Frame f = seq.Load(i, io::kIrLeft | io::kIrRight);
    const auto t0 = Clock::now();
    sgbm->compute(Wrap(f.ir_left), Wrap(stereo ? f.ir_right : seq.pattern), d16);
    ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    depth::DisparityToDepth(ToFloat(d16, r.min), geometry, &z);
    depth::RegisterDepthToRgb(z, seq.rig, &z_rgb);
    for (float v : z_rgb.pixels()) valid += v > 0;
    pixels += static_cast<double>(z_rgb.size());
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    io::WriteDepthPng((fs::path(out) / name).string(), z_rgb, seq.rig.depth_scale);
  }
  std::cout << "{\"mode\": \"" << a.at("--mode") << "\", \"frames\": " << n
            << ", \"disparity_min\": " << r.min << ", \"disparities\": " << r.count
            << ", \"ms_per_frame\": " << ms / n << ", \"valid_fraction\": " << valid / pixels << "}"
            << std::endl;
  return 0;
}

struct StereoScore {
  double epe = 0, bad3 = 0, density = 0, bad3_all = 0;
};

// EPE and bad-3px (error > 3 px) over ground-truth pixels where the estimate is valid; bad3_all
// counts missing estimates as bad.
StereoScore Score(const ImageF32& est, const ImageF32& gt) {
  double n = 0, nv = 0, sum = 0, bad = 0;
  for (size_t i = 0; i < gt.size(); ++i) {
    const float g = gt.data()[i], e = est.data()[i];
    if (!(g > 0) || !std::isfinite(g)) continue;
    ++n;
    if (!(e > 0)) continue;
    ++nv;
    const double err = std::abs(e - g);
    sum += err;
    bad += err > 3.0;
  }
  StereoScore s;
  s.epe = sum / std::max(nv, 1.0);
  s.bad3 = bad / std::max(nv, 1.0);
  s.density = nv / std::max(n, 1.0);
  s.bad3_all = (bad + (n - nv)) / std::max(n, 1.0);
  return s;
}

void PrintScore(const std::string& name, const StereoScore& s, double ms, bool last) {
  std::cout << "    \"" << name << "\": {\"epe\": " << s.epe << ", \"bad3\": " << s.bad3
            << ", \"density\": " << s.density << ", \"bad3_with_missing\": " << s.bad3_all
            << ", \"ms\": " << ms << "}" << (last ? "\n" : ",\n");
}

int Stereo(const std::map<std::string, std::string>& a) {
  const std::string dir = a.at("--data");
  const int threads = a.count("--threads") ? std::stoi(a.at("--threads")) : 2;
  cv::setNumThreads(threads);
  ThreadPool pool(threads);
  struct Pair {
    std::string name, left, right;
    ImageF32 gt;
    int count;
  };
  std::vector<Pair> pairs;
  {
    const std::string k = dir + "/KITTI_2015/training";
    const ImageU16 raw = io::ReadGray16(k + "/disp_occ_0/000046_10.png");
    ImageF32 gt(raw.width(), raw.height(), 0.0f);
    for (size_t i = 0; i < raw.size(); ++i) gt.data()[i] = raw.data()[i] / 256.0f;
    pairs.push_back({"kitti2015_000046_10", k + "/image_2/000046_10.png",
                     k + "/image_3/000046_10.png", gt, 192});
  }
  {
    const std::string s = dir + "/SCENE_FLOW";
    pairs.push_back({"flyingthings3d_A-0032-0006", s + "/RGB_cleanpass/left/A-0032-0006.png",
                     s + "/RGB_cleanpass/right/A-0032-0006.png",
                     io::ReadPfm(s + "/disparity/left/A-0032-0006.pfm"), 160});
  }
  std::cout << "{\n";
  for (size_t p = 0; p < pairs.size(); ++p) {
    const Pair& pr = pairs[p];
    const ImageU8 left = io::ReadGray8(pr.left, {}, true);
    const ImageU8 right = io::ReadGray8(pr.right, {}, true);
    std::cout << "  \"" << pr.name << "\": {\n    \"disparities\": " << pr.count << ",\n";
    // Ours with the defaults (intensity refinement, fits below R^2 0.6 invalid, plane
    // smoothing), without the smoothing, with the refinement keeping every pixel, and with the
    // parabola only (neither refined nor smoothed).
    struct Variant {
      const char* name;
      bool refine;
      double min_fit;
      bool smooth;
    };
    const double min_fit = depth::SgmOptions{}.refine_min_fit;
    for (const Variant& v : {Variant{"ours_sgm8", true, min_fit, true},
                             Variant{"ours_sgm8_no_smooth", true, min_fit, false},
                             Variant{"ours_sgm8_refine_keep_all", true, 0.0, true},
                             Variant{"ours_sgm8_parabola_only", false, 0.0, false}}) {
      depth::SgmOptions o;
      o.refine = v.refine;
      o.refine_min_fit = v.min_fit;
      o.smooth = v.smooth;
      depth::SgmMatcher m(o, pool);
      depth::SgmResult r;
      m.Match(left, right, {0, pr.count}, &r);
      const auto t0 = Clock::now();
      m.Match(left, right, {0, pr.count}, &r);
      PrintScore(v.name, Score(r.disparity, pr.gt),
                 std::chrono::duration<double, std::milli>(Clock::now() - t0).count(), false);
    }
    const char* modes[] = {"3way", "sgbm", "hh"};
    for (int i = 0; i < 3; ++i) {
      auto sgbm = MakeSgbm(0, pr.count, Mode(modes[i]));
      cv::Mat d16;
      const auto t0 = Clock::now();
      sgbm->compute(Wrap(left), Wrap(right), d16);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      PrintScore(std::string("opencv_") + modes[i], Score(ToFloat(d16, 0), pr.gt), ms, i == 2);
    }
    std::cout << "  }" << (p + 1 < pairs.size() ? ",\n" : "\n");
  }
  std::cout << "}" << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::string cmd = argc > 1 ? argv[1] : "";
    const auto args = ParseArgs(argc, argv, 2);
    if (cmd == "sgbm-depth") return SgbmDepth(args);
    if (cmd == "stereo") return Stereo(args);
    std::cerr << "usage: sgm_peer sgbm-depth --sequence DIR --out DIR --mode 3way|sgbm|hh "
                 "[--frames N] | sgm_peer stereo --data DIR"
              << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "sgm_peer: error: " << e.what() << std::endl;
    return 1;
  }
}
