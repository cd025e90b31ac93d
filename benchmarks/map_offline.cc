// The Gaussian map alone, without tracking or the asynchronous mapper: keyframes every EVERY-th
// frame at their ground-truth poses, with sgm (decoded again) or gt depth, STEPS optimisation
// steps after each (a 300-frame preset's async run gets ~20 per keyframe), then the rendered
// surface depth (the run's metric) and the input depth against the ground truth at every
// keyframe on the same pixels, split into pixels near ground-truth depth edges (a jump above
// 5 % within 2 px) and the rest, and PSNR. Settings that change the map only can be compared
// here deterministically and in a minute per preset. JSON on stdout.
//
// Usage: map_offline SEQUENCE sgm|gt STEPS [EVERY=10] [mapping.FIELD=VALUE ...]
// (FIELD: any MapOptions field, e.g. mapping.occupancy_voxel=0.01 mapping.depth_weight_new=1)

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <vector>

#include "depth_edges.h"
#include "nslslam/core/error.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/depth/decoder.h"
#include "nslslam/gsmap/gaussian_map.h"
#include "nslslam/gsmap/losses.h"
#include "nslslam/gsmap/median_depth.h"
#include "nslslam/io/sequence.h"
#include "nslslam/pipeline/decoder_source.h"
#include "nslslam/pipeline/depth_source.h"

namespace {

using namespace nsl;

struct Errors {
  double abs = 0, sq = 0;
  size_t n = 0, in_front = 0;  // in front: more than 10 mm closer than the truth
  void Add(double e) {
    abs += std::abs(e);
    sq += e * e;
    ++n;
    in_front += e < -0.01;
  }
  nlohmann::json Json() const {
    const double d = static_cast<double>(n ? n : 1);
    return {{"mae_mm", 1e3 * abs / d},
            {"rmse_mm", 1e3 * std::sqrt(sq / d)},
            {"in_front_fraction", static_cast<double>(in_front) / d},
            {"pixels", n}};
  }
};

// Sets a MapOptions field from "name=value" (numbers, booleans as 0/1/true/false, strings).
void SetField(gsmap::MapOptions* o, const std::string& arg) {
  const size_t eq = arg.find('=');
  const std::string prefix = "mapping.";
  Require(eq != std::string::npos && arg.rfind(prefix, 0) == 0,
          "expected mapping.FIELD=VALUE, got '", arg, "'");
  const std::string name = arg.substr(prefix.size(), eq - prefix.size()),
                    value = arg.substr(eq + 1);
  bool found = false;
  o->VisitFields([&](const char* field, auto& member, const char*) {
    if (name != field) return;
    found = true;
    using T = std::decay_t<decltype(member)>;
    if constexpr (std::is_same_v<T, bool>) {
      Require(value == "0" || value == "1" || value == "true" || value == "false", arg,
              ": expected a boolean");
      member = value == "1" || value == "true";
    } else if constexpr (std::is_same_v<T, std::string>) {
      member = value;
    } else {
      char* end = nullptr;
      const double v = std::strtod(value.c_str(), &end);
      Require(end != value.c_str() && *end == '\0' && std::isfinite(v), arg, ": not a number");
      member = static_cast<T>(v);
    }
  });
  Require(found, "no MapOptions field '", name, "'");
}

int Run(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr,
                 "usage: map_offline SEQUENCE sgm|gt STEPS [EVERY=10] [mapping.FIELD=VALUE ...]\n");
    return 2;
  }
  const std::string seq_dir = argv[1], input_kind = argv[2];
  const int steps = std::atoi(argv[3]);
  int every = 10, first_option = 4;
  if (argc > 4 && std::string(argv[4]).find('=') == std::string::npos) {
    every = std::atoi(argv[4]);
    first_option = 5;
  }
  Require(steps >= 0 && every >= 1, "STEPS must be >= 0 and EVERY >= 1");
  gsmap::MapOptions options;
  std::vector<std::string> overrides;
  for (int a = first_option; a < argc; ++a) {
    SetField(&options, argv[a]);
    overrides.emplace_back(argv[a]);
  }
  options.Validate();
  const io::Sequence seq = io::OpenSequence(seq_dir);
  ThreadPool pool(2);
  auto registry = pipeline::DepthSourceRegistry::WithBuiltins();
  pipeline::RegisterDecoderSources(&registry, depth::DepthOptions{});
  const std::unique_ptr<pipeline::DepthSource> source = registry.Create(input_kind, seq, pool);
  gsmap::GaussianMap map(options);
  for (int i = 0; i < seq.size(); i += every) {
    const auto pose = seq.GroundTruthPose(i);
    Require(pose.has_value(), seq_dir, ": frame ", i, " has no ground-truth pose");
    const io::Frame frame = seq.Load(i, io::kRgb | source->parts());
    map.AddKeyframe(i, frame.rgb, source->Depth(frame), seq.rig.rgb, *pose, pool);
    map.Optimize(steps, pool);
  }
  Errors rendered, input, rendered_edges, input_edges, rendered_rest, input_rest;
  double psnr = 0;
  int keyframes = 0;
  gsmap::Rasterizer raster;
  for (const gsmap::MapKeyframe& kf : map.keyframes()) {
    const gsmap::RenderView view{kf.camera, kf.world_from_cam.Inverse()};
    const gsmap::RenderOutput& out = raster.Forward(map.params(), view, pool);
    psnr += gsmap::Psnr(out.color, kf.color);
    ++keyframes;
    const ImageF32 surface =
        gsmap::SurfaceDepth(map.params(), view, raster.projected(), raster.options(), pool,
                            static_cast<float>(options.surface_tolerance));
    const int f = seq.rig.rgb.width / kf.camera.width;
    const DepthImage gt = gsmap::DownsampleDepth(seq.Load(kf.frame_index, io::kDepthGt).depth_gt, f,
                                                 options.block_depth_spread);
    for (int y = 0; y < gt.height(); ++y)
      for (int x = 0; x < gt.width(); ++x) {
        const float t = gt(x, y), in = kf.depth(x, y), a = out.alpha(x, y), s = surface(x, y);
        if (!(t > 0 && in > 0 && a > 0.5f && s > 0)) continue;
        const bool edge = bench::NearDepthEdge(gt, x, y);
        rendered.Add(s - t);
        input.Add(in - t);
        (edge ? rendered_edges : rendered_rest).Add(s - t);
        (edge ? input_edges : input_rest).Add(in - t);
      }
  }
  nlohmann::json j;
  j["sequence"] = seq_dir;
  j["input"] = input_kind;
  j["steps_per_keyframe"] = steps;
  j["every"] = every;
  j["overrides"] = overrides;
  j["keyframes"] = keyframes;
  j["gaussians"] = map.params().size();
  j["psnr"] = keyframes ? psnr / keyframes : 0.0;
  j["rendered"] = rendered.Json();
  j["input_depth"] = input.Json();
  j["near_edges"] = {{"rendered", rendered_edges.Json()}, {"input", input_edges.Json()}};
  j["elsewhere"] = {{"rendered", rendered_rest.Json()}, {"input", input_rest.Json()}};
  std::printf("%s\n", j.dump(2).c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "map_offline: error: %s\n", e.what());
    return 1;
  }
}
