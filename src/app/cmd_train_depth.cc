// nslslam train-depth: train the neural decoder (or its monocular prior) on synthesised sequences.

#include <limits>

#include "app.h"
#include "nslslam/core/log.h"
#include "nslslam/depth_neural/training.h"
#include "signals.h"

namespace nsl::app {
namespace {

struct TrainArgs {
  neural::TrainOptions o;
  std::string stage = "decoder", prior = "context", prior_net = "small", crop;
};

}  // namespace

void AddTrainDepthCommand(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand(
      "train-depth",
      "train the neural structured-light decoder (--stage decoder) or its monocular prior "
      "(--stage prior) on synthesised sequences; resumes from the run folder's checkpoint "
      "(JSON summary on stdout)");
  auto a = std::make_shared<TrainArgs>();
  neural::TrainOptions& o = a->o;
  cmd->add_option("--data", o.data, "training sequences, or folders of sequences (repeatable)")
      ->required();
  cmd->add_option("--val", o.validation, "held-out sequences or folders of them (repeatable)");
  cmd->add_option("--out", o.out,
                  "run folder: checkpoint.pt, optimizer.pt, train_log.jsonl, and weights.pt when "
                  "the last step is reached; an existing checkpoint is resumed")
      ->required();
  cmd->add_option("--stage", a->stage, "prior | decoder")->capture_default_str();
  cmd->add_option("--prior-weights", o.prior_weights,
                  "decoder stage: the prior stage's weights.pt, frozen into the decoder");
  cmd->add_option("--prior", a->prior,
                  "how the decoder uses the prior: context | posthoc | none (new runs)")
      ->capture_default_str();
  cmd->add_option("--prior-net", a->prior_net,
                  "the prior network: small (trained by --stage prior) | depth_anything_v2 "
                  "(--prior-weights: a converted ViT-S checkpoint, docs/neural_decoder.md)")
      ->capture_default_str();
  cmd->add_option("--steps", o.steps, "total optimiser steps")->capture_default_str();
  cmd->add_option("--batch", o.batch, "crops per step")->capture_default_str();
  cmd->add_option("--crop", a->crop, "crop WIDTHxHEIGHT at the training scale (default 448x128)");
  cmd->add_option("--scale", o.scale, "image scale the network sees (as depth.neural.scale)")
      ->capture_default_str();
  cmd->add_option("--lr", o.learning_rate, "peak learning rate (AdamW)")->capture_default_str();
  cmd->add_option("--iterations", o.net.iterations, "GRU iterations (new runs)")
      ->capture_default_str();
  cmd->add_option("--hidden", o.net.hidden, "GRU state channels (new runs)")->capture_default_str();
  cmd->add_option("--feature-channels", o.net.feature_channels, "matching features (new runs)")
      ->capture_default_str();
  cmd->add_option("--context-channels", o.net.context_channels, "context width (new runs)")
      ->capture_default_str();
  cmd->add_option("--gru-levels", o.net.gru_levels, "GRU scales 1/4 .. 1/16 (new runs)")
      ->capture_default_str();
  cmd->add_option("--corr-levels", o.net.corr_levels, "correlation pyramid levels (new runs)")
      ->capture_default_str();
  cmd->add_option("--corr-radius", o.net.corr_radius, "correlation lookup radius (new runs)")
      ->capture_default_str();
  cmd->add_option("--prior-width", o.net.prior_width, "prior base width (prior stage, new runs)")
      ->capture_default_str();
  cmd->add_option("--frame-stride", o.frame_stride, "every n-th frame of each sequence")
      ->capture_default_str();
  cmd->add_option("--max-frames", o.max_frames_per_sequence, "frames per sequence (0 = all)")
      ->capture_default_str();
  cmd->add_option("--val-frames", o.validation_frames, "validation frames")->capture_default_str();
  cmd->add_option("--checkpoint-every", o.checkpoint_every, "steps between checkpoints")
      ->capture_default_str();
  cmd->add_option("--validate-every", o.validate_every, "steps between validations")
      ->capture_default_str();
  cmd->add_option("--max-seconds", o.max_seconds,
                  "stop with a checkpoint after this long (0 = run all steps)")
      ->capture_default_str();
  cmd->add_option("--seed", o.seed, "initialisation and batch seed")->capture_default_str();
  cmd->callback([&ctx, a] {
    ctx.Prepare();
    neural::TrainOptions t = a->o;
    t.stage = ParseNameOrFail<neural::TrainStage>(a->stage, "--stage");
    t.net.prior = ParseNameOrFail<neural::PriorUse>(a->prior, "--prior");
    t.net.prior_net = ParseNameOrFail<neural::PriorNet>(a->prior_net, "--prior-net");
    if (!a->crop.empty()) ParseSize(a->crop, "--crop", &t.crop_width, &t.crop_height);
    t.threads = ctx.config.threads.Resolved();
    const StopOnSignals signals;
    const neural::TrainResult r = neural::TrainDepth(t, [] { return StopOnSignals::Requested(); });
    nlohmann::json j = {{"command", "train-depth"},
                        {"stage", a->stage},
                        {"out", t.out},
                        {"step", r.step},
                        {"steps", t.steps},
                        {"finished", r.finished},
                        {"first_loss", r.first_loss},
                        {"last_loss", r.last_loss},
                        {"seconds", r.seconds},
                        {"train_frames", r.samples}};
    if (r.has_validation) {
      j["validation"] = {{"epe_px", r.validation.epe},
                         {"bad1", r.validation.bad1},
                         {"depth_rmse_m", r.validation.depth_rmse},
                         {"depth_mae_m", r.validation.depth_mae},
                         {"valid", r.validation.valid},
                         {"log_depth_l1", r.validation.log_depth_l1}};
    }
    PrintJson(j);
    if (StopOnSignals::Requested()) ctx.exit_code = 128 + StopOnSignals::Signal();
  });
}

}  // namespace nsl::app
