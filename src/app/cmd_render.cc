// nslslam render: render a Gaussian map (3DGS PLY) along a trajectory into colour and depth PNGs.

#include <filesystem>
#include <regex>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/gsmap/median_depth.h"
#include "nslslam/gsmap/rasterizer.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

struct RenderArgs {
  std::string gaussians, trajectory, sequence, camera, out;
  double min_alpha = 0.5;
  std::string depth_kind = "surface";
};

PinholeCamera ParseCamera(const std::string& s) {
  static const std::regex re(
      R"(^\s*(\d+)\s*,\s*(\d+)\s*,\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*$)");
  std::smatch m;
  Require(std::regex_match(s, m, re), "--camera must be W,H,fx,fy,cx,cy, got '", s, "'");
  PinholeCamera c(std::stod(m[3]), std::stod(m[4]), std::stod(m[5]), std::stod(m[6]),
                  std::stoi(m[1]), std::stoi(m[2]));
  c.Validate("--camera");
  return c;
}

uint8_t ToByte(float v) {
  return static_cast<uint8_t>(std::lround(255.0f * std::clamp(v, 0.0f, 1.0f)));
}

}  // namespace

void AddRenderCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "render", "render a Gaussian map along a trajectory (colour and depth PNGs)");
  auto a = std::make_shared<RenderArgs>();
  cmd->add_option("--gaussians", a->gaussians, "3DGS PLY (e.g. gaussians.ply of nslslam run)")
      ->required();
  cmd->add_option("--trajectory", a->trajectory, "poses to render from (TUM, world_from_cam)")
      ->required();
  cmd->add_option("--sequence", a->sequence, "take the camera from this sequence's RGB camera");
  cmd->add_option("--camera", a->camera, "camera as W,H,fx,fy,cx,cy (instead of --sequence)");
  cmd->add_option(
         "--depth-kind", a->depth_kind,
         "surface: the strongest surface along each ray (the depth the run's metrics "
         "report; mapping.surface_tolerance groups the layers); median: where the ray "
         "meets the Gaussian at which the transmittance falls below 0.5; mean: "
         "alpha-weighted mean of the Gaussians' centre depths (what the optimisation uses)")
      ->capture_default_str()
      ->check(CLI::IsMember({"surface", "median", "mean"}));
  cmd->add_option("--min-alpha", a->min_alpha,
                  "mean depth is written where the rendered alpha exceeds this")
      ->capture_default_str()
      ->check(FiniteNumber("in [0, 1)", [](double v) { return v >= 0 && v < 1; }));
  cmd->add_option("--out", a->out, "output directory (color/ and depth/ inside)")->required();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    Require(a->sequence.empty() != a->camera.empty(),
            "render: give exactly one of --sequence, --camera");
    const PinholeCamera cam = a->camera.empty()
                                  ? io::OpenSequence(a->sequence, ctx.config.sequence).rig.rgb
                                  : ParseCamera(a->camera);
    const gsmap::GaussianParams g = gsmap::FromGaussianCloud(io::ReadGaussians(a->gaussians));
    const Trajectory traj = io::ReadTumTrajectory(a->trajectory);
    Require(!traj.empty(), a->trajectory, ": no poses");
    for (const char* sub : {"color", "depth"}) {
      CreateOutputDirectory((fs::path(a->out) / sub).string());
      RemovePreviousOutputs((fs::path(a->out) / sub).string(), IsFrameFileName);
    }
    ThreadPool pool(ctx.config.threads);
    gsmap::Rasterizer raster;
    const auto progress = ProgressLogger("render");
    for (size_t i = 0; i < traj.size(); ++i) {
      const gsmap::RenderView view{cam, traj[i].world_from_cam.Inverse()};
      const gsmap::RenderOutput& out = raster.Forward(g, view, pool);
      ImageRgb8 rgb(cam.width, cam.height);
      DepthImage depth(cam.width, cam.height, 0.0f);
      if (a->depth_kind == "median") {
        depth = gsmap::MedianDepth(g, view, raster.projected(), raster.options(), pool);
      } else if (a->depth_kind == "surface") {
        depth = gsmap::SurfaceDepth(g, view, raster.projected(), raster.options(), pool,
                                    static_cast<float>(ctx.config.map.surface_tolerance));
      }
      for (size_t k = 0; k < rgb.size(); ++k) {
        const gsmap::Vec3f& c = out.color.data()[k];
        rgb.data()[k] = Rgb8{ToByte(c.x()), ToByte(c.y()), ToByte(c.z())};
        const float al = out.alpha.data()[k];
        if (a->depth_kind == "mean" && al > a->min_alpha)
          depth.data()[k] = out.depth.data()[k] / al;
      }
      char name[32];
      std::snprintf(name, sizeof(name), "%06zu.png", i);
      io::WriteRgb8((fs::path(a->out) / "color" / name).string(), rgb);
      io::WriteDepthPng((fs::path(a->out) / "depth" / name).string(), depth, 5000.0);
      progress(static_cast<int>(i + 1), static_cast<int>(traj.size()));
    }
    PrintJson({{"command", "render"},
               {"frames", traj.size()},
               {"gaussians", g.size()},
               {"width", cam.width},
               {"height", cam.height},
               {"depth_scale", 5000.0},
               {"out", a->out}});
  });
}

}  // namespace nsl::app
