// How close a run's Gaussian map renders depth to the ground truth, and where it does not:
// renders `gaussians.ply` of `nslslam run --out RUN` at every N-th frame's estimated pose (at the
// map's resolution: input / DOWNSAMPLE, block-downsampled like the map's keyframes) with each depth
// rule (surface, ray-surface median, centre median, mean) and compares them, and the input depth
// (sgm decoded again, or gt), with the ground truth on the same pixels: MAE, quantiles, and the
// split between pixels near ground-truth depth edges (a depth jump above 5 % within 2 px) and the
// rest (near edges also: the fractions more than 10 mm behind and in front). JSON on stdout.
//
// Usage: map_depth SEQUENCE RUN [sgm|gt] [EVERY=10] [DOWNSAMPLE=2] [SURFACE_TOLERANCE]
// (the tolerance defaults to MapOptions::surface_tolerance, the map's own)

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "depth_edges.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/decoder.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/gsmap/gaussian_map.h"
#include "nslslam/gsmap/median_depth.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/sequence.h"
#include "nslslam/io/trajectory_io.h"
#include "nslslam/pipeline/decoder_source.h"
#include "nslslam/pipeline/depth_source.h"

namespace {

using namespace nsl;

struct Errors {
  std::vector<float> all;
  double edge_sum = 0, rest_sum = 0;
  size_t edge_n = 0, rest_n = 0;
  size_t edge_behind = 0, edge_in_front = 0;  // near edges: more than 10 mm behind / in front
  void Add(float signed_error, bool edge) {
    const float e = std::abs(signed_error);
    if (edge && signed_error > 0.01f) ++edge_behind;
    if (edge && signed_error < -0.01f) ++edge_in_front;
    all.push_back(e);
    (edge ? edge_sum : rest_sum) += e;
    ++(edge ? edge_n : rest_n);
  }
  nlohmann::json Json() {
    nlohmann::json j;
    if (all.empty()) return j;
    double sum = 0;
    for (float v : all) sum += v;
    auto q = [&](double p) {
      const size_t k = std::min(all.size() - 1, static_cast<size_t>(p * all.size()));
      std::nth_element(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(k), all.end());
      return static_cast<double>(all[k]);
    };
    j["mae_mm"] = 1e3 * sum / all.size();
    j["q50_mm"] = 1e3 * q(0.5);
    j["q90_mm"] = 1e3 * q(0.9);
    j["q99_mm"] = 1e3 * q(0.99);
    j["near_edges_mae_mm"] = edge_n ? 1e3 * edge_sum / edge_n : 0.0;
    j["elsewhere_mae_mm"] = rest_n ? 1e3 * rest_sum / rest_n : 0.0;
    j["near_edges_behind_fraction"] = edge_n ? static_cast<double>(edge_behind) / edge_n : 0.0;
    j["near_edges_in_front_fraction"] = edge_n ? static_cast<double>(edge_in_front) / edge_n : 0.0;
    return j;
  }
};

int Run(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr,
                 "usage: map_depth SEQUENCE RUN [sgm|gt] [EVERY=10] [DOWNSAMPLE=2] "
                 "[SURFACE_TOLERANCE=mapping.surface_tolerance]\n");
    return 2;
  }
  const std::string seq_dir = argv[1], run = argv[2];
  const std::string input_kind = argc > 3 ? argv[3] : "sgm";
  const int every = argc > 4 ? std::atoi(argv[4]) : 10;
  const int f = argc > 5 ? std::atoi(argv[5]) : 2;
  const gsmap::MapOptions map_defaults;
  const float tolerance =
      static_cast<float>(argc > 6 ? std::atof(argv[6]) : map_defaults.surface_tolerance);
  Require(every >= 1 && f >= 1, "EVERY and DOWNSAMPLE must be >= 1");
  const io::Sequence seq = io::OpenSequence(seq_dir);
  const gsmap::GaussianParams g =
      gsmap::FromGaussianCloud(io::ReadGaussians(run + "/gaussians.ply"));
  const Trajectory traj = io::ReadTumTrajectory(run + "/trajectory.txt");
  Require(static_cast<int>(traj.size()) == seq.size(), run,
          "/trajectory.txt: one pose per frame expected");
  ThreadPool pool(2);
  auto registry = pipeline::DepthSourceRegistry::WithBuiltins();
  pipeline::RegisterDecoderSources(&registry, depth::DepthOptions{});
  const std::unique_ptr<pipeline::DepthSource> source = registry.Create(input_kind, seq, pool);
  const PinholeCamera cam = gsmap::DownsampledCamera(seq.rig.rgb, f);
  gsmap::Rasterizer raster;
  std::map<std::string, Errors> errors;
  size_t compared = 0, gt_pixels = 0;
  for (int i = 0; i < seq.size(); i += every) {
    const gsmap::RenderView view{cam, traj[static_cast<size_t>(i)].world_from_cam.Inverse()};
    const gsmap::RenderOutput& out = raster.Forward(g, view, pool);
    const auto& pr = raster.projected();
    const ImageF32 surface = gsmap::SurfaceDepth(g, view, pr, raster.options(), pool, tolerance);
    const ImageF32 median = gsmap::MedianDepth(g, view, pr, raster.options(), pool);
    const ImageF32 centre =
        gsmap::MedianDepth(g, view, pr, raster.options(), pool, gsmap::MedianDepthAt::kCentre);
    const io::Frame frame = seq.Load(i, io::kDepthGt | source->parts());
    const DepthImage gt =
        gsmap::DownsampleDepth(frame.depth_gt, f, map_defaults.block_depth_spread);
    const DepthImage in =
        gsmap::DownsampleDepth(source->Depth(frame), f, map_defaults.block_depth_spread);
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const float t = gt(x, y);
        if (!(t > 0)) continue;
        ++gt_pixels;
        const float a = out.alpha(x, y), s = surface(x, y), m = median(x, y), c = centre(x, y);
        const float z = in(x, y);
        if (!(z > 0 && a > 0.5f && s > 0 && m > 0 && c > 0)) continue;
        const bool edge = bench::NearDepthEdge(gt, x, y);
        errors["surface"].Add(s - t, edge);
        errors["median"].Add(m - t, edge);
        errors["median_centre"].Add(c - t, edge);
        errors["mean"].Add(out.depth(x, y) / a - t, edge);
        errors["input"].Add(z - t, edge);
        ++compared;
      }
  }
  nlohmann::json j;
  j["sequence"] = seq_dir;
  j["run"] = run;
  j["input"] = input_kind;
  j["every"] = every;
  j["size"] = std::to_string(cam.width) + "x" + std::to_string(cam.height);
  j["surface_tolerance"] = tolerance;
  j["gaussians"] = g.size();
  j["compared_fraction"] = gt_pixels ? static_cast<double>(compared) / gt_pixels : 0.0;
  j["near_edges_fraction"] =
      compared ? static_cast<double>(errors["input"].edge_n) / compared : 0.0;
  for (auto& [name, e] : errors) j["depth"][name] = e.Json();
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "map_depth: error: %s\n", e.what());
    return 1;
  }
}
