// nslslam demo: runs what exists end to end on built-in synthetic data and says what it did.
// Today: synthesise a short structured-light sequence, read it back, reconstruct it from its
// ground-truth depth and poses, and evaluate that reconstruction against the scene's surface.
// The SLAM stages (depth decoding, tracking, mapping, backend) join this chain as they land.

#include <chrono>
#include <filesystem>
#include <iostream>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"
#include "nslslam/recon/depth_fusion.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

struct DemoArgs {
  std::string out = "demo_out";
  std::string preset = "room0";
  int frames = 60;
  std::string size = "424x240";
};

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

void AddDemoCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "demo", "synthesise a short sequence, run what exists of the system, evaluate, report");
  auto a = std::make_shared<DemoArgs>();
  cmd->add_option("--out", a->out, "output directory")->capture_default_str();
  cmd->add_option("--preset", a->preset, "procedural scene")->capture_default_str();
  cmd->add_option("--frames", a->frames, "number of frames")->capture_default_str();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    const auto t_all = std::chrono::steady_clock::now();
    ThreadPool pool(ctx.config.threads);
    std::error_code ec;
    fs::create_directories(a->out, ec);
    Require(!ec, a->out, ": cannot create output directory (", ec.message(), ")");
    const std::string seq_dir = (fs::path(a->out) / "sequence").string();
    nlohmann::json timings, stages = nlohmann::json::array();

    // 1. Synthesis.
    auto t = std::chrono::steady_clock::now();
    synth::SynthOptions so = ctx.config.synth;
    so.sl = ctx.config.synth_sl;
    so.preset = a->preset;
    so.frames = a->frames;
    so.width = 424;
    so.height = 240;
    const synth::SynthReport sr = synth::Synthesize(so, seq_dir, pool, ProgressLogger("synth"));
    timings["synth_s"] = Seconds(t);
    stages.push_back("synth");

    // 2. Read it back through the sequence reader (format auto-detection).
    t = std::chrono::steady_clock::now();
    const io::Sequence seq = io::OpenSequence(seq_dir, ctx.config.sequence);
    Require(seq.size() == sr.frames, seq_dir, ": read back ", seq.size(), " frames, wrote ",
            sr.frames);

    // 3. Reconstruction by reprojecting depth along the trajectory. Until the depth decoder and
    //    the tracker exist, this uses the ground-truth depth and poses (an upper bound).
    recon::VoxelCloud cloud;
    for (int i = 0; i < seq.size(); ++i) {
      const io::Frame f = seq.Load(i, io::kRgb | io::kDepthGt);
      const auto pose = seq.GroundTruthPose(i);
      Require(pose.has_value(), seq_dir, ": frame ", i, " has no ground-truth pose");
      cloud.AddFrame(f.depth_gt, &f.rgb, seq.rig.rgb, *pose);
    }
    io::PointCloud pc;
    cloud.Extract(&pc.points, &pc.colors);
    const std::string recon_path = (fs::path(a->out) / "reconstruction.ply").string();
    io::WritePointCloud(recon_path, pc, true);
    timings["reconstruction_s"] = Seconds(t);
    stages.push_back("reconstruction (ground-truth depth and poses)");

    // 4. Evaluation of the reconstruction against scene.ply.
    t = std::chrono::steady_clock::now();
    const io::TriangleMesh gt_mesh = io::ReadTriangleMesh(seq.scene_mesh);
    eval::TriangleMesh mesh;
    for (const auto& v : gt_mesh.vertices) mesh.vertices.push_back(v.cast<double>());
    for (const auto& f : gt_mesh.faces) mesh.faces.push_back({f[0], f[1], f[2]});
    std::vector<Vec3> est;
    est.reserve(pc.points.size());
    for (const auto& p : pc.points) est.push_back(p.cast<double>());
    // Recall is over the whole scene surface, including parts this short sequence never saw.
    const eval::ReconResult rr = eval::ComputeReconMetrics(est, mesh, ctx.config.recon, pool);
    timings["evaluation_s"] = Seconds(t);
    stages.push_back("evaluation");
    timings["total_s"] = Seconds(t_all);

    nlohmann::json metrics = {
        {"sequence", seq_dir},
        {"frames", seq.size()},
        {"reconstruction",
         {{"source", "ground-truth depth and poses"},
          {"points", pc.points.size()},
          {"precision", rr.precision},
          {"recall", rr.recall},
          {"fscore", rr.fscore},
          {"accuracy_mean", rr.accuracy_mean},
          {"completion_mean", rr.completion_mean},
          {"threshold", rr.threshold}}},
        {"not_yet_built", {"depth decoder (sgm, neural)", "tracking", "gaussian map", "backend"}}};
    WriteJsonFile((fs::path(a->out) / "metrics.json").string(), metrics);
    WriteJsonFile((fs::path(a->out) / "timings.json").string(), timings);
    io::WriteTumTrajectory((fs::path(a->out) / "trajectory_groundtruth.txt").string(),
                           seq.groundtruth, "ground truth of the demo sequence");

    std::cout << "nslslam demo finished in " << timings["total_s"].get<double>() << " s\n"
              << "  synthesised " << sr.frames << " frames of '" << a->preset << "' ("
              << ToString(sr.rig.mode) << " mode, " << sr.rig.ir_left.width << "x"
              << sr.rig.ir_left.height << ", baseline " << sr.rig.baseline() << " m, beta "
              << sr.beta << ") into " << seq_dir << "\n"
              << "  read it back as format '" << seq.format << "'\n"
              << "  reconstructed " << pc.points.size()
              << " points from ground-truth depth and poses -> " << recon_path << "\n"
              << "  against scene.ply at " << rr.threshold * 100 << " cm: precision "
              << rr.precision << ", recall " << rr.recall << " (of the whole scene), F-score "
              << rr.fscore << "\n"
              << "  not built yet: depth decoding, tracking, Gaussian map, backend\n"
              << "  wrote metrics.json and timings.json in " << a->out << "\n";
  });
}

}  // namespace nsl::app
