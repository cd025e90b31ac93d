#pragma once
// What `nslslam run` reports, built in one place with its own serialiser: metrics.json (the
// evaluation, when the sequence has ground truth), timings.json (stages, tracking sub-stages,
// map growth, memory), tracking_frames.json (every frame's tracking result) and the summary
// printed on stdout. Key names are part of the command-line contract (shared/contract).

#include <nlohmann/json.hpp>
#include <string>

#include "nslslam/io/sequence.h"
#include "nslslam/pipeline/pipeline.h"

namespace nsl::pipeline {

// Wall times measured around the pipeline by its caller.
struct RunTimes {
  double total_s = 0;       // the whole command
  double write_s = 0;       // writing trajectory, reconstruction, Gaussians, frames
  double evaluation_s = 0;  // EvaluateRun
  int threads = 1;
};

nlohmann::json ToJson(const tracking::TrackingResult& frame);
nlohmann::json ToJson(const eval::AteResult& ate);
nlohmann::json ToJson(const eval::ReconResult& recon, const std::string& scope);
nlohmann::json ToJson(const MapQuality& quality);

class RunReport {
 public:
  // anchors: whether the anchor term was on (tracking.anchors).
  RunReport(const io::Sequence& sequence, const PipelineResult& result, const RunMetrics& metrics,
            bool anchors);

  // metrics.json: "complete" true, or false with "stopped": "interrupted" when the caller
  // stopped the run early (PipelineResult::stopped_early); the evaluation where the sequence has
  // something to evaluate against.
  nlohmann::json Metrics() const;
  // metrics.json of a run without a result: "complete" false and "stopped" `stopped` ("running":
  // written before the first frame, so that a run that dies leaves it; "error", with `error`,
  // the message).
  static nlohmann::json Unfinished(const std::string& sequence, const std::string& stopped,
                                   const std::string& error = "");
  nlohmann::json Frames() const;
  nlohmann::json Timings(const RunTimes& times) const;
  nlohmann::json Summary(const std::string& out_dir) const;

 private:
  nlohmann::json TrackingSummary() const;
  double TrackingFps() const;

  const io::Sequence& sequence_;
  const PipelineResult& result_;
  const RunMetrics& metrics_;
  bool anchors_;
};

}  // namespace nsl::pipeline
