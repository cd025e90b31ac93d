// nslslam depth: decode a structured-light sequence into metric depth PNGs (RGB frame).

#include <chrono>
#include <filesystem>
#include <limits>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/depth_neural/neural_decoder.h"
#include "nslslam/io/image_io.h"

namespace fs = std::filesystem;

namespace nsl::app {
namespace {

// The earlier decode's frame files are removed before decoding: --out must not be a folder the
// sequence's own frames are read from, or its images would go.
void RefuseSequenceFolder(const io::Sequence& seq, const std::string& out) {
  std::error_code ec;
  const fs::path dir = fs::weakly_canonical(out, ec);
  if (ec) return;  // the output folder's own check names the problem
  auto same = [&](const std::string& folder) {
    std::error_code e;
    return !folder.empty() && fs::weakly_canonical(folder, e) == dir && !e;
  };
  Require(!same(seq.root), "--out ", out, ": is the sequence's own folder; choose another");
  for (const io::FrameFiles* f : {&seq.frames.front(), &seq.frames.back()})
    for (const std::string* file :
         {&f->ir_left, &f->ir_right, &f->rgb, &f->depth_gt, &f->sensor_depth})
      Require(file->empty() || !same(fs::path(*file).parent_path().string()), "--out ", out,
              ": holds the sequence's own frames; choose another folder");
}

struct DepthArgs {
  std::string sequence, out, decoder;
  int frames = 0;
  int first = 0;
};

}  // namespace

void AddDepthCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "depth", "decode structured-light IR into metric depth PNGs (JSON summary on stdout)");
  auto a = std::make_shared<DepthArgs>();
  cmd->add_option("--sequence", a->sequence, "sequence directory (projector or stereo mode)")
      ->required();
  cmd->add_option("--decoder", a->decoder, "sgm | neural (default: depth.decoder)");
  cmd->add_option(
         "--out", a->out,
         "output directory for NNNNNN.png 16-bit depth maps (the NNNNNN.png of an earlier run "
         "there are removed first)")
      ->required();
  const CLI::Range non_negative(0, std::numeric_limits<int>::max());
  cmd->add_option("--frames", a->frames, "decode at most N frames (0 = all)")->check(non_negative);
  cmd->add_option("--first", a->first, "first frame to decode")->check(non_negative);
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    depth::DepthOptions o = ctx.config.depth;
    if (!a->decoder.empty()) o.decoder = a->decoder;
    WithPrefix("depth", [&] { o.Validate(); });
    const io::Sequence seq = io::OpenSequence(a->sequence, ctx.config.sequence);
    Require(seq.rig.has_ir(), a->sequence, ": sequence has no IR images (format ", seq.format,
            ", mode none); nslslam depth needs ir_left/ and ir_right/ or pattern.png");
    Require(seq.has(io::kIrLeft), a->sequence, ": sequence has no ir_left/ images");
    const bool stereo = seq.rig.mode == SlMode::kStereo;
    if (stereo) {
      Require(seq.has(io::kIrRight), a->sequence, ": stereo sequence has no ir_right/ images");
    } else {
      Require(!seq.pattern.empty(), a->sequence,
              ": projector-mode sequence has no pattern (pattern.png)");
    }
    Require(a->first < seq.size(), "--first ", a->first, " is beyond the ", seq.size(), " frames");
    ThreadPool pool(ctx.config.threads);
    std::unique_ptr<depth::DepthDecoder> decoder = depth::CreateDepthDecoder(o.decoder, o, pool);
    const int end = a->frames > 0 ? std::min(seq.size(), a->first + a->frames) : seq.size();
    const int total = end - a->first;
    RefuseSequenceFolder(seq, a->out);
    CreateOutputDirectory(a->out);
    // Every frame file goes, not only those this run writes: a frame of an earlier run would
    // pose as one of this run's, and hide a frame that this run failed to decode.
    RemovePreviousOutputs(a->out, IsFrameFileName);
    // The SGM kernels' instruction set, or LibTorch for the network.
    const std::string kernels = o.decoder == "sgm" ? depth::SgmKernelName() : "libtorch";
    log::Info("depth: decoder ", decoder->name(), " (kernels ", kernels, ", ", pool.size(),
              " threads) on ", total, " frames of ", a->sequence);
    const auto progress = ProgressLogger("depth");
    const unsigned parts = io::kIrLeft | (stereo ? io::kIrRight : 0u);
    depth::DecodeResult result;
    double decode_ms = 0, valid = 0;
    size_t pixels = 0;
    const Stopwatch wall_time;
    for (int i = a->first; i < end; ++i) {
      const io::Frame f = seq.Load(i, parts);
      depth::DecoderInput in;
      in.rig = &seq.rig;
      in.ir_left = &f.ir_left;
      in.right = stereo ? &f.ir_right : &seq.pattern;
      decoder->Decode(in, &result);
      decode_ms += result.ms;
      for (float z : result.depth_rgb.pixels()) valid += z > 0.0f ? 1 : 0;
      pixels += result.depth_rgb.size();
      char name[32];
      std::snprintf(name, sizeof(name), "%06d.png", i);
      io::WriteDepthPng((fs::path(a->out) / name).string(), result.depth_rgb, seq.rig.depth_scale);
      progress(i - a->first + 1, total);
    }
    const double wall = wall_time.Ms();
    PrintJson({{"command", "depth"},
               {"decoder", decoder->name()},
               {"kernels", kernels},
               {"threads", pool.size()},
               {"frames", total},
               {"out", a->out},
               {"ms_per_frame", total > 0 ? decode_ms / total : 0.0},
               {"wall_ms_per_frame", total > 0 ? wall / total : 0.0},
               {"valid_fraction", pixels > 0 ? valid / static_cast<double>(pixels) : 0.0},
               {"depth_scale", seq.rig.depth_scale}});
  });
}

}  // namespace nsl::app
