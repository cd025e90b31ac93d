// nslslam export colmap: a run's poses (and its reconstruction as points) as a COLMAP text model.

#include <filesystem>
#include <nlohmann/json.hpp>

#include "app.h"
#include "nslslam/eval/ate.h"
#include "nslslam/io/colmap.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/sequence.h"
#include "nslslam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

struct ExportArgs {
  std::string run, sequence, trajectory, points, out;
  double max_dt = 1e-3;
};

// The sequence a run folder was made from (metrics.json's "sequence").
std::string SequenceOfRun(const std::string& run) {
  const std::string metrics = (fs::path(run) / "metrics.json").string();
  Require(fs::exists(metrics), metrics, ": missing (is --run a folder written by nslslam run?)");
  const nlohmann::json j = ReadJsonFile(metrics);
  Require(j.contains("sequence") && j["sequence"].is_string(), metrics,
          ": has no \"sequence\" to take the camera and image names from; give --sequence");
  return j["sequence"].get<std::string>();
}

}  // namespace

void AddExportCommand(CLI::App& app, Context& ctx) {
  CLI::App* exp = app.add_subcommand("export", "write a run's results in other tools' formats");
  exp->require_subcommand(1);
  CLI::App* cmd = exp->add_subcommand(
      "colmap",
      "the poses as a COLMAP text model (cameras.txt, images.txt, points3D.txt) for splatting "
      "and NeRF tools; image names relative to the folder of the sequence's colour images");
  auto a = std::make_shared<ExportArgs>();
  cmd->add_option("--run", a->run,
                  "a folder of nslslam run: its trajectory.txt, reconstruction.ply and sequence");
  cmd->add_option("--sequence", a->sequence,
                  "the sequence (camera, image names; default: the run's)");
  cmd->add_option("--trajectory", a->trajectory, "poses (TUM, world_from_cam; default: the run's)");
  cmd->add_option("--points", a->points,
                  "PLY points for points3D.txt (default: the run's reconstruction.ply; 'none' = "
                  "no points)");
  cmd->add_option("--max-dt", a->max_dt, "a pose belongs to a frame within this time (s)")
      ->capture_default_str()
      ->check(FiniteNumber("positive", [](double v) { return v > 0; }));
  cmd->add_option("--out", a->out, "output folder of the model")->required();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    const fs::path run(a->run);
    if (a->sequence.empty()) {
      Require(!a->run.empty(), "export colmap: give --run or --sequence");
      a->sequence = SequenceOfRun(a->run);
    }
    if (a->trajectory.empty()) {
      Require(!a->run.empty(), "export colmap: give --run or --trajectory");
      a->trajectory = (run / "trajectory.txt").string();
    }
    if (a->points.empty() && !a->run.empty()) a->points = (run / "reconstruction.ply").string();
    const io::Sequence seq = io::OpenSequence(a->sequence, ctx.config.sequence);
    Require(seq.has(io::kRgb), a->sequence, ": has no colour images to name in images.txt");
    const Trajectory traj = io::ReadTumTrajectory(a->trajectory);
    Require(!traj.empty(), a->trajectory, ": no poses");
    // The colour images on disk may be another camera's than the rig's RGB one (7-Scenes: the
    // colour camera beside the depth camera, registered on load): the model describes the files.
    PinholeCamera cam = seq.rig.rgb;
    SE3 rgb_from_files;
    if (seq.rgb_warp) {
      cam = seq.rgb_warp->camera;
      rgb_from_files = seq.rgb_warp->rgb_from_depth.Inverse();
    }
    std::vector<double> frame_stamps, pose_stamps;
    for (const io::FrameFiles& f : seq.frames) frame_stamps.push_back(f.timestamp);
    for (const StampedPose& p : traj) pose_stamps.push_back(p.timestamp);
    std::vector<io::ColmapImage> images;
    for (const eval::TimestampMatch& m :
         eval::AssociateTimestamps(frame_stamps, pose_stamps, a->max_dt)) {
      const std::string name =
          fs::path(seq.frames[static_cast<size_t>(m.a)].rgb).filename().string();
      images.push_back({name, traj[static_cast<size_t>(m.b)].world_from_cam * rgb_from_files});
    }
    const int without_pose = seq.size() - static_cast<int>(images.size());
    Require(!images.empty(), a->trajectory, ": no pose within --max-dt ", a->max_dt,
            " s of a frame of ", a->sequence);
    io::PointCloud points;
    if (!a->points.empty() && a->points != "none") points = io::ReadPointCloud(a->points);
    io::WriteColmapTextModel(a->out, cam, images, points);
    PrintJson({{"command", "export colmap"},
               {"images", images.size()},
               {"frames_without_pose", without_pose},
               {"points", points.size()},
               {"image_folder", fs::path(seq.frames.front().rgb).parent_path().string()},
               {"out", a->out}});
  });
}

}  // namespace nsl::app
