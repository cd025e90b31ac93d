// nslslam synth: write a structured-light sequence (own format) from a procedural preset, a user
// mesh, or a real Replica / TUM RGB-D sequence.

#include <chrono>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/synthesizer.h"

namespace nsl::app {
namespace {

struct SynthArgs {
  std::string preset = "room0", mesh, from_replica, from_tum, out, size, pattern, mode, realism;
  int seed = 0, frames = 300;
};

}  // namespace

// Progress every ~10 % (and at least every 10 s) through the logger.
std::function<void(int, int)> ProgressLogger(const std::string& what) {
  auto start = std::chrono::steady_clock::now();
  auto last = std::make_shared<std::chrono::steady_clock::time_point>(start);
  return [what, start, last](int done, int total) {
    const auto now = std::chrono::steady_clock::now();
    const int step = std::max(1, total / 10);
    if (done % step != 0 && done != total && now - *last < std::chrono::seconds(10)) return;
    *last = now;
    const double s = std::chrono::duration<double>(now - start).count();
    log::Info(what, ": ", done, "/", total, " frames, ", s, " s (", done / std::max(s, 1e-9),
              " frames/s)");
  };
}

void AddSynthCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd =
      app.add_subcommand("synth", "synthesise a structured-light sequence with exact ground truth");
  auto a = std::make_shared<SynthArgs>();
  std::string presets;
  for (const auto& n : synth::PresetNames()) presets += (presets.empty() ? "" : ", ") + n;
  cmd->add_option("--preset", a->preset, "procedural scene: " + presets)->capture_default_str();
  cmd->add_option("--mesh", a->mesh, "render a user mesh (PLY or OBJ) instead of a preset");
  cmd->add_option("--from-replica", a->from_replica,
                  "turn a Replica sequence (NICE-SLAM release) into Replica-SL");
  cmd->add_option("--from-tum", a->from_tum, "turn a TUM RGB-D sequence into SL");
  cmd->add_option("--seed", a->seed, "random seed (scene, trajectory, pattern, noise)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--frames", a->frames, "number of frames")->capture_default_str();
  AddConfigFlag(cmd, ctx, "--fps", "synth.fps", "frame rate (default: synth.fps)");
  cmd->add_option("--mode", a->mode, "projector | stereo (default: synth.mode)");
  cmd->add_option("--size", a->size, "image size WIDTHxHEIGHT (default 848x480)");
  cmd->add_option("--pattern", a->pattern, "d435 | kinect | PNG file (default: synth.pattern)");
  cmd->add_option("--realism", a->realism,
                  ChoicesOf<synth::Realism>() +
                      ": easy = clean, handheld = hand-held motion, motion blur, the real D435 dot "
                      "density, sensor and calibration errors (section synth.handheld; default: "
                      "synth.realism)");
  cmd->add_option("--out", a->out, "output sequence directory")->required();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    synth::SynthOptions o = ctx.config.synth;
    o.sl = ctx.config.synth_sl;
    o.preset = a->preset;
    o.mesh = a->mesh;
    o.from_replica = a->from_replica;
    o.from_tum = a->from_tum;
    o.seed = a->seed;
    o.frames = a->frames;
    if (!a->mode.empty()) o.mode = ParseNameOrFail<SlMode>(a->mode, "synth --mode");
    if (!a->pattern.empty()) o.pattern = a->pattern;
    if (!a->realism.empty())
      o.realism = ParseNameOrFail<synth::Realism>(a->realism, "synth --realism");
    if (!a->size.empty()) ParseSize(a->size, "--size", &o.width, &o.height);
    o.Validate();
    ThreadPool pool(ctx.config.threads);
    log::Info("synth: ", o.frames, " frames of ",
              !o.mesh.empty()           ? o.mesh
              : !o.from_replica.empty() ? o.from_replica
              : !o.from_tum.empty()     ? o.from_tum
                                        : o.preset,
              " at ", o.width, "x", o.height, " (", ToName(o.mode), " mode, ", ToName(o.realism),
              " realism) into ", a->out);
    const synth::SynthReport r = synth::Synthesize(o, a->out, pool, ProgressLogger("synth"));
    PrintJson({{"command", "synth"},
               {"out", a->out},
               {"frames", r.frames},
               {"skipped_frames", r.skipped_frames},
               {"mode", ToName(r.rig.mode)},
               {"realism", ToName(o.realism)},
               {"fast_turns", r.fast_turns},
               {"width", r.rig.ir_left.width},
               {"height", r.rig.ir_left.height},
               {"baseline_m", r.rig.baseline()},
               {"beta", r.beta},
               {"plane_segment", {r.plane_segment_begin, r.plane_segment_end}},
               {"loop_frame", r.loop_frame},
               {"seconds", r.seconds},
               {"frames_per_second", r.frames / std::max(r.seconds, 1e-9)}});
  });
}

}  // namespace nsl::app
