#pragma once
// report.html: one self-contained HTML page about one run, viewable offline (file://, no network):
// the metrics table, the trajectory against ground truth or a reference (top-down and side, as
// the ATE aligns), the ATE over time, the runtime breakdown, a few frames (IR-left, the depth the
// run used, its error against ground-truth depth) and an interactive 3D view of the
// reconstruction and the trajectories (three.js, embedded in the binary and inlined in the page).
//
// The plots are inline SVG written here, so they need no script; the 3D view is built by the
// page's script, which shows a message instead where the browser has no WebGL. When every part
// is built and no script error occurred, the page sets <div id="report-status"> to "ok" ("ok-2d"
// without WebGL; "error: ..." otherwise): what the headless-browser test reads.
//
// The module computes nothing the run did not: numbers in the tables are metrics.json's and
// timings.json's; the plots align the trajectories with eval::ComputeAte (se3 against ground
// truth, first-frame against a reference trajectory), which reproduces the run's ATE.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nslslam/core/image.h"
#include "nslslam/core/trajectory.h"
#include "nslslam/eval/ate.h"
#include "nslslam/io/ply.h"

namespace nsl::report {

struct ReportOptions {
  bool enabled = true;
  // The 3D view shows at most this many reconstruction points (a fixed-seed random subset), which
  // bounds the page (15 bytes a point before base64) and the browser's work.
  int max_points = 100000;
  // Frames are shown at most this wide (px): three fit side by side in the page, and full-size
  // PNGs would be most of the page.
  int image_width = 384;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("enabled", enabled, "write report.html into the run folder (nslslam run, demo, batch)");
    v("max_points", max_points, "largest number of reconstruction points in the 3D view");
    v("image_width", image_width, "largest width (px) of the frames shown");
  }
};

// One frame shown in the report. Depth images are metres in the RGB camera, 0 = none.
struct ReportFrame {
  int index = 0;
  double timestamp = 0;
  ImageU8 ir_left;      // empty: not shown
  DepthImage depth;     // the depth the run used; empty: not shown
  DepthImage depth_gt;  // empty: no error map
  std::string note;     // shown under the frame (e.g. why a part is missing)
};

// What the trajectory is plotted against.
enum class ReferenceKind {
  kNone,
  kGroundTruth,  // the sequence's ground truth: aligned se3, as metrics.json's ate.se3
  kReference,    // a reference tracker (reference.txt): aligned first-frame, as `eval gap`
};

struct ReportInput {
  std::string title;       // shown as the page's heading and <title> (e.g. the run folder)
  nlohmann::json metrics;  // metrics.json as the run wrote it
  nlohmann::json timings;  // timings.json (may be null)
  nlohmann::json frames;   // tracking_frames.json (may be null): per-frame status, LOST frames
  Trajectory estimate;     // trajectory.txt: world_from_rgb
  Trajectory reference;    // ground truth or reference, per reference_kind
  ReferenceKind reference_kind = ReferenceKind::kNone;
  eval::AteOptions ate;           // association (max_dt, offset) as the run's evaluation used
  io::PointCloud reconstruction;  // reconstruction.ply, in the estimate's world
  std::vector<ReportFrame> images;
  std::vector<std::string> notes;  // shown at the top (e.g. "the sequence was not found")
};

// The page as a string. Throws nsl::Error for inconsistent input (images of mismatched sizes,
// non-finite points) naming the part.
std::string HtmlReport(const ReportInput& input, const ReportOptions& options = {});

// Writes HtmlReport(input, options) to `path` (io::AtomicFile: the file appears complete or not
// at all). Throws nsl::Error naming the file when it cannot be written.
void WriteHtmlReport(const ReportInput& input, const std::string& path,
                     const ReportOptions& options = {});

}  // namespace nsl::report
