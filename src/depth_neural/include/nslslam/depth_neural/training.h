#pragma once
// Training of the neural decoder on synthesised structured-light sequences (nslslam train-depth).
//
// Two stages, each in its own run folder: `prior` trains the monocular prior (IR-left -> log
// depth at 1/4, L1); `decoder` freezes a trained prior (copied from prior_weights) and trains the
// rest with RAFT's sequence loss sum_i gamma^(N-1-i) |d_i - d_true| and a confidence term (binary
// cross-entropy of |d_N - d_true| < 1 px), over the pixels whose match lies inside the crop. A run
// folder holds checkpoint.pt (weights + step), optimizer.pt and train_log.jsonl; a run started on a
// folder with a checkpoint resumes from it, so a long training may be stopped and resumed any
// number of times. weights.pt is written when the last step is reached.

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "nslslam/core/enum_names.h"
#include "nslslam/depth_neural/net_options.h"

namespace nsl::neural {

enum class TrainStage { kPrior, kDecoder };

}  // namespace nsl::neural

template <>
struct nsl::EnumNames<nsl::neural::TrainStage> {
  static constexpr std::pair<neural::TrainStage, const char*> kNames[] = {
      {neural::TrainStage::kPrior, "prior"}, {neural::TrainStage::kDecoder, "decoder"}};
};

namespace nsl::neural {

struct TrainOptions {
  std::vector<std::string> data;        // sequence folders, or folders of sequence folders
  std::vector<std::string> validation;  // the same, held out; empty = no validation
  std::string out;                      // the run folder
  TrainStage stage = TrainStage::kDecoder;
  // Decoder stage, new run: the weights whose prior is frozen in ("" = only with prior none).
  std::string prior_weights;
  NetOptions net;  // a new run's architecture (a resumed run keeps its checkpoint's)
  int steps = 3000;
  int batch = 4;
  // At the training scale, multiples of NetOptions::kMultiple; wide, because a crop's first d
  // columns have no match inside it (those pixels are left out of the loss).
  int crop_width = 448;
  int crop_height = 128;
  // The images are scaled by this first; the weights record it, and the decoder runs at it.
  // Full resolution by default: at 0.5 the procedural pattern's dots (5 px apart at 848 wide)
  // alias.
  double scale = 1.0;
  double learning_rate = 4e-4;
  double weight_decay = 1e-5;
  double gamma = 0.9;
  double confidence_weight = 0.2;
  int frame_stride = 2;             // every n-th frame of a sequence
  int max_frames_per_sequence = 0;  // 0 = all
  int validation_frames = 24;       // validation frames used (evenly spread)
  int log_every = 10;
  int checkpoint_every = 100;
  int validate_every = 250;
  double max_seconds = 0;  // stop (with a checkpoint) after this long; 0 = no limit
  int seed = 1;
  int threads = 2;

  void Validate() const;
};

struct ValidationScore {
  double epe = 0;           // mean |d - d_true| (px at the training scale)
  double bad1 = 0;          // share of pixels with |d - d_true| > 1 px
  double depth_rmse = 0;    // m, over the confident pixels
  double depth_mae = 0;     // m, over the confident pixels
  double valid = 0;         // share of ground-truth pixels kept at confidence >= 0.5
  double log_depth_l1 = 0;  // prior stage: mean |log z - log z_true| at 1/4
};

struct TrainResult {
  int64_t step = 0;       // the step reached
  bool finished = false;  // all steps done (weights.pt written)
  double last_loss = 0;
  double first_loss = 0;  // mean loss of this session's first log interval
  double seconds = 0;
  int samples = 0;
  bool has_validation = false;
  ValidationScore validation;
};

// Throws nsl::Error for bad options, data without depth ground truth, or unreadable weights.
// `stop` is asked after every step; true checkpoints and returns.
TrainResult TrainDepth(const TrainOptions& options, const std::function<bool()>& stop = {});

}  // namespace nsl::neural
