// nslslam demo: runs what exists end to end on built-in synthetic data and says what it did.
// It synthesises a short structured-light sequence, reads it back, decodes its depth with SGM,
// tracks, maps and reconstructs, evaluates against the ground truth and writes report.html. The
// neural decoder joins this chain when it lands.

#include <filesystem>
#include <iostream>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

struct DemoArgs {
  std::string out = "demo_out";
  std::string preset = "room0";
  int frames = 60;
  std::string size = "424x240";
};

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
    const Stopwatch total;
    synth::SynthOptions so = ctx.config.synth;
    so.sl = ctx.config.synth_sl;
    so.preset = a->preset;
    so.frames = a->frames;
    so.width = 424;
    so.height = 240;
    so.Validate();  // bad flags fail before anything is written
    ThreadPool pool(ctx.config.threads);
    CreateOutputDirectory(a->out);
    const std::string seq_dir = (fs::path(a->out) / "sequence").string();
    nlohmann::json timings, stages = nlohmann::json::array();

    // 1. Synthesis.
    Stopwatch t;
    const synth::SynthReport sr = synth::Synthesize(so, seq_dir, pool, ProgressLogger("synth"));
    timings["synth_s"] = t.Seconds();
    stages.push_back("synth");

    // 2. Read it back through the sequence reader (format auto-detection).
    const io::Sequence seq = io::OpenSequence(seq_dir, ctx.config.sequence);
    Require(seq.size() == sr.frames, seq_dir, ": read back ", seq.size(), " frames, wrote ",
            sr.frames);

    // 3. The system on it: SGM depth from the IR frames, tracking, map, reconstruction, evaluation.
    t.Restart();
    RunRequest req;
    req.sequence = seq_dir;
    req.out = (fs::path(a->out) / "run").string();
    req.depth = "sgm";
    const nlohmann::json run = RunAndWrite(ctx, req);
    timings["run_s"] = t.Seconds();
    timings["total_s"] = total.Seconds();
    WriteJsonFile((fs::path(a->out) / "timings.json").string(), timings);

    std::cout << "nslslam demo finished in " << timings["total_s"].get<double>() << " s\n"
              << "  synthesised " << sr.frames << " frames of '" << a->preset << "' ("
              << ToName(sr.rig.mode) << " mode, " << sr.rig.ir_left.width << "x"
              << sr.rig.ir_left.height << ", baseline " << sr.rig.baseline() << " m, beta "
              << sr.beta << ") into " << seq_dir << "\n"
              << "  read it back as format '" << seq.format << "'\n"
              << "  ran the system with SGM depth: " << run["frames"] << " frames, "
              << run["keyframes"] << " keyframes, " << run["lost_frames"] << " lost\n";
    if (run.contains("ate_first_frame_rmse")) {
      std::cout << "  ATE against ground truth: first-frame "
                << run["ate_first_frame_rmse"].get<double>() << " m, se3 "
                << run["ate_se3_rmse"].get<double>() << " m\n";
    }
    if (run.contains("fscore")) {
      std::cout << "  reconstruction F-score at 5 cm vs scene.ply (whole scene): "
                << run["fscore"].get<double>() << "\n";
    }
    std::cout << "  not built yet: neural decoder\n"
              << "  outputs (trajectory.txt, reconstruction.ply, gaussians.ply, metrics.json, "
                 "timings.json, report.html) in "
              << req.out << "\n";
    if (ctx.config.report.enabled)
      std::cout << "  report: " << (fs::absolute(fs::path(req.out)) / "report.html").string()
                << " (open it in a browser; it works offline)\n";
  });
}

}  // namespace nsl::app
