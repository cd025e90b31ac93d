#pragma once
// Many runs of `nslslam run`, one result folder each under one output folder: the machinery that
// batch, ablate and sweep share (shards for the array jobs of an existing scheduler, --summarize,
// a failed run as a row with its error, SIGINT / SIGTERM between runs, the exit status).

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app.h"

namespace nsl::app {

// "i/N": this process takes the entries k with k mod N = i (counted from 0).
struct Shard {
  int index = 0, count = 1;
  bool Takes(size_t k) const { return static_cast<int>(k % static_cast<size_t>(count)) == index; }
  std::string Name() const { return Str(index, "/", count); }
  // The stem of a shard's own summary files: `stem` alone for the whole matrix (one shard or
  // --summarize), else stem_shard_i_of_N, so that shards never write one file.
  std::string Stem(const std::string& stem, bool summarize) const;
};
// Parses --shard's "i/N" with 0 <= i < N, naming the flag on bad input.
Shard ParseShard(const std::string& text);

// One run: a sequence with a depth source and --set overrides, into its own folder.
struct MatrixEntry {
  std::string folder;             // relative to the matrix's output folder ("room0/row1")
  std::string sequence;           // the sequence folder
  std::string depth;              // the depth source ("" = pipeline.depth)
  std::vector<std::string> sets;  // applied after the global --set
  std::string where;              // names the entry in its config errors ("manifest.txt:3")
};

struct MatrixOptions {
  Shard shard;
  bool summarize = false;  // run nothing: read every entry's folder into its row
  std::string command;     // the log's prefix ("batch")
};

struct MatrixResult {
  // Per entry taken (every entry with summarize), in entry order: the entry's index in `rows`'
  // "entry" and the folder's RunRow.
  nlohmann::json rows = nlohmann::json::array();
  int failed = 0;       // rows with status error or missing
  int interrupted = 0;  // rows with status interrupted
  int signal = 0;       // the signal that stopped the matrix between or during runs, 0 if none
  // 128 + the signal when interrupted, 1 when a run failed or is missing, else 0.
  int ExitCode() const;
};

// Runs the entries the shard takes, in order, each like `nslslam run` (RunAndWrite) with the
// context's --config and --set and then the entry's --set; a run that fails is logged and its row
// has status error. After SIGINT / SIGTERM the run at work stops at the next frame and no further
// run starts (their rows are read from their folders as they are).
MatrixResult RunMatrix(Context& ctx, const std::vector<MatrixEntry>& entries,
                       const std::string& out, const MatrixOptions& options);

// What a result folder says (its metrics.json and timings.json; numbers a run did not measure are
// null): status (complete | error with `error` | missing | running | interrupted), frames,
// ate_se3_rmse, ate_first_frame_rmse, fscore (with a scene mesh), lost_frames, loops,
// feedback_events and feedback_keyframes (with the backend), tracking_fps, seconds,
// frames_per_second. The row of a run that failed with `error` holds no numbers.
nlohmann::json RunRow(const std::filesystem::path& dir, const std::string& error);

// A number for a Markdown table: v * scale with `digits` decimals, "-" when v is not a number.
std::string FormatNumber(const nlohmann::json& v, double scale, int digits);

}  // namespace nsl::app
