#include "nslslam/report/html_report.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <utility>

#include "embedded.h"
#include "images.h"
#include "nslslam/core/error.h"
#include "nslslam/io/atomic_file.h"
#include "svg.h"

namespace nsl::report {

void ReportOptions::Validate() const {
  Require(max_points >= 0, "max_points must be non-negative, got ", max_points);
  Require(image_width >= 16 && image_width <= 8192, "image_width must be in [16, 8192], got ",
          image_width);
}

namespace {

using nlohmann::json;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

constexpr const char* kEstimateColor = "#e6550d";
constexpr const char* kReferenceColor = "#3182bd";
constexpr const char* kFirstFrameColor = "#31a354";
constexpr const char* kLostColor = "#d62728";
// Plot widths that fit two to a row in the page's 1240 px column (report.css).
constexpr int kHalfWidth = 580, kFullWidth = 1172;

// ---------------------------------------------------------------------------------------------
// The run's JSON

const json* Find(const json& j, const std::string& path) {
  const json* cur = &j;
  size_t start = 0;
  while (true) {
    if (!cur->is_object()) return nullptr;
    const size_t dot = path.find('.', start);
    const auto it = cur->find(path.substr(start, dot == std::string::npos ? dot : dot - start));
    if (it == cur->end()) return nullptr;
    cur = &*it;
    if (dot == std::string::npos) return cur;
    start = dot + 1;
  }
}

double Number(const json& j, const std::string& path) {
  const json* v = Find(j, path);
  return v && v->is_number() ? v->get<double>() : kNaN;
}

std::string String(const json& j, const std::string& path) {
  const json* v = Find(j, path);
  return v && v->is_string() ? v->get<std::string>() : std::string();
}

// A JSON value as the tables show it.
std::string Display(const json& v, double scale = 1.0) {
  if (v.is_null()) return "not measured";
  if (v.is_boolean()) return v.get<bool>() ? "yes" : "no";
  if (v.is_number_integer() && scale == 1.0) return std::to_string(v.get<long long>());
  if (v.is_number()) return FormatNumber(v.get<double>() * scale, 4);
  if (v.is_string()) return v.get<std::string>();
  if (v.is_array()) {
    if (v.empty()) return "[]";
    const bool scalars = std::all_of(v.begin(), v.end(), [](const json& e) {
      return e.is_number() || e.is_string() || e.is_boolean();
    });
    if (!scalars || v.size() > 12) return "[" + std::to_string(v.size()) + " values]";
    std::string s = "[";
    for (const json& e : v) s += (s.size() > 1 ? ", " : "") + Display(e);
    return s + "]";
  }
  return "{…}";
}

// A length in metres as "0.923 mm", "2.40 cm" or "2.67 m".
std::string Length(double m) {
  const double a = std::abs(m);
  if (!std::isfinite(m)) return FormatNumber(m);
  if (a < 0.01) return FormatNumber(m * 1000, 3) + " mm";
  if (a < 1) return FormatNumber(m * 100, 3) + " cm";
  return FormatNumber(m, 4) + " m";
}

// The unit for lengths up to `top` metres: millimetres below 2 cm, centimetres below 2 m.
struct Unit {
  double scale;
  const char* name;
};
Unit LengthUnit(double top) {
  if (top < 0.02) return {1000, "mm"};
  if (top < 2) return {100, "cm"};
  return {1, "m"};
}

// Every leaf of `j` as (path, value): the page's "all values" table.
void Flatten(const json& j, const std::string& prefix,
             std::vector<std::pair<std::string, std::string>>* rows) {
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it)
      Flatten(it.value(), prefix.empty() ? it.key() : prefix + "." + it.key(), rows);
    return;
  }
  rows->emplace_back(prefix, Display(j));
}

// JSON inside <script>: "</" would end the element early, "<\/" is the same JSON string.
std::string ScriptSafeJson(const std::string& dumped) {
  std::string out;
  out.reserve(dumped.size());
  for (size_t i = 0; i < dumped.size(); ++i) {
    out += dumped[i];
    if (dumped[i] == '<' && i + 1 < dumped.size() && dumped[i + 1] == '/') out += '\\';
  }
  return out;
}

bool ContainsNoCase(std::string_view text, std::string_view needle) {
  return std::search(text.begin(), text.end(), needle.begin(), needle.end(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) ==
                  std::tolower(static_cast<unsigned char>(b));
         }) != text.end();
}

// ---------------------------------------------------------------------------------------------
// Alignment and the plotting plane

struct Aligned {
  bool ok = false;
  eval::AteResult primary;  // se3 against ground truth, first-frame against a reference
  bool has_first_frame = false;
  eval::AteResult first_frame;  // ground truth: the paper's first-frame-aligned ATE
  std::string message;          // why there is no alignment
};

Aligned Align(const ReportInput& in) {
  Aligned a;
  if (in.reference_kind == ReferenceKind::kNone || in.reference.empty()) return a;
  eval::AteOptions o = in.ate;
  const bool gt = in.reference_kind == ReferenceKind::kGroundTruth;
  o.align = gt ? eval::Alignment::kSe3 : eval::Alignment::kFirstFrame;
  try {
    a.primary = eval::ComputeAte(in.reference, in.estimate, o);
    a.ok = true;
    if (gt) {
      o.align = eval::Alignment::kFirstFrame;
      a.first_frame = eval::ComputeAte(in.reference, in.estimate, o);
      a.has_first_frame = true;
    }
  } catch (const Error& e) {
    a.ok = false;
    a.message = e.what();
  }
  return a;
}

// The plots' axes: `up` against gravity, (h1, h2) the horizontal plane, seen from above.
struct Basis {
  Vec3 up = Vec3::UnitZ(), h1 = Vec3::UnitX(), h2 = Vec3::UnitY();
  std::string up_name = "z", h1_name = "x", h2_name = "y";
  bool snapped = true;  // the axes are the world's
};

// "+z" for "z", "−y" as it is: the side a view looks from.
std::string Signed(const std::string& axis_name) {
  return axis_name.rfind("\u2212", 0) == 0 || axis_name == "up" ? axis_name : "+" + axis_name;
}

std::string AxisName(const Vec3& axis) {
  int k = 0;
  axis.cwiseAbs().maxCoeff(&k);
  return std::string(axis[k] < 0 ? "\u2212" : "") + "xyz"[k];
}

// Cameras are OpenCV frames (y down), so a camera's -y is its up; the mean over a trajectory is
// the world's up, off by the average tilt of the camera. When a world axis lies within 30 degrees
// of it (a ground-truth world is usually gravity-aligned: z up in the synthetic scenes), that
// axis is up and the plane is the world's; otherwise the plane's first axis is the main direction
// of the motion.
Basis ChooseBasis(const std::vector<SE3>& cameras, const std::vector<Vec3>& positions) {
  Basis b;
  Vec3 up = Vec3::Zero();
  for (const SE3& c : cameras) up -= c.Rotation().col(1);
  if (up.norm() < 1e-6 * std::max<double>(1, static_cast<double>(cameras.size()))) return b;
  up.normalize();
  int k = 0;
  up.cwiseAbs().maxCoeff(&k);
  if (std::abs(up[k]) > std::cos(30.0 * M_PI / 180.0)) {
    b.up = Vec3::Unit(k) * (up[k] < 0 ? -1.0 : 1.0);
    b.h1 = Vec3::Unit(k == 0 ? 1 : 0);
    b.h2 = b.up.cross(b.h1);
    b.up_name = AxisName(b.up);
    b.h1_name = AxisName(b.h1);
    b.h2_name = AxisName(b.h2);
    return b;
  }
  b.snapped = false;
  b.up = up;
  const Mat3 plane = Mat3::Identity() - up * up.transpose();
  Vec3 mean = Vec3::Zero();
  for (const Vec3& p : positions) mean += p;
  mean /= std::max<double>(1, static_cast<double>(positions.size()));
  Mat3 cov = Mat3::Zero();
  for (const Vec3& p : positions) {
    const Vec3 d = plane * (p - mean);
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(cov);
  Vec3 h1 = eig.eigenvalues()(2) > 1e-12 ? Vec3(eig.eigenvectors().col(2)) : Vec3::Zero();
  if (h1.norm() < 0.5) h1 = plane * (std::abs(up.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY());
  b.h1 = h1.normalized();
  b.h2 = b.up.cross(b.h1);
  b.up_name = "up";
  b.h1_name = "a";
  b.h2_name = "b";
  return b;
}

// ---------------------------------------------------------------------------------------------
// The page, section by section

class Page {
 public:
  Page(const ReportInput& in, const ReportOptions& opt) : in_(in), opt_(opt), aligned_(Align(in)) {
    // Estimate poses in the reference's world (identity without one); per estimate row, the
    // frame's tracking status where tracking_frames.json has one row per trajectory row.
    const SE3 g = aligned_.ok ? aligned_.primary.gt_from_est : SE3();
    for (const StampedPose& p : in_.estimate) est_.push_back(g * p.world_from_cam);
    if (in_.frames.is_array() && in_.frames.size() == in_.estimate.size())
      for (size_t i = 0; i < in_.frames.size(); ++i)
        if (String(in_.frames[i], "status") == "lost") lost_rows_.push_back(i);
    if (aligned_.ok)
      for (const eval::TimestampMatch& m : aligned_.primary.matches)
        ref_.push_back(in_.reference[static_cast<size_t>(m.a)].world_from_cam);
    std::vector<Vec3> positions;
    for (const SE3& p : ref_) positions.push_back(p.Translation());
    for (const SE3& p : est_) positions.push_back(p.Translation());
    const bool gt = in_.reference_kind == ReferenceKind::kGroundTruth;
    basis_ = ChooseBasis(gt && !ref_.empty() ? ref_ : est_, positions);
  }

  std::string Html();

 private:
  std::string Header() const;
  std::string Summary() const;
  std::string TrajectorySection();
  std::string AteSection();
  std::string RuntimeSection();
  std::string FramesSection() const;
  std::string ViewSection() const;
  std::string AllValuesSection() const;

  std::string ReferenceName() const {
    return in_.reference_kind == ReferenceKind::kGroundTruth ? "ground truth" : "reference";
  }
  std::string Plot(const PlotSpec& s) {
    ++plots_;
    return LinePlotSvg(s);
  }
  std::string Bars(const std::string& id, const std::string& title, const std::string& unit,
                   const std::vector<Bar>& bars, int width) {
    ++plots_;
    return BarChartSvg(id, title, unit, bars, width);
  }

  const ReportInput& in_;
  const ReportOptions& opt_;
  Aligned aligned_;
  std::vector<SE3> est_, ref_;
  std::vector<size_t> lost_rows_;
  Basis basis_;
  int plots_ = 0;
};

std::string Page::Header() const {
  const json& m = in_.metrics;
  const json* complete = Find(m, "complete");
  const bool done = complete && complete->is_boolean() && complete->get<bool>();
  std::string status =
      done
          ? "<span class=\"badge complete\">complete</span>"
          : "<span class=\"badge incomplete\">incomplete: " +
                Escape(String(m, "stopped").empty() ? "unknown" : String(m, "stopped")) + "</span>";
  std::string o = "<header><h1>nslslam run report</h1>\n<p>" + status + " " + Escape(in_.title) +
                  "</p>\n<p>sequence <code>" + Escape(String(m, "sequence")) + "</code> (" +
                  Escape(String(m, "format")) + "), depth source <b>" +
                  Escape(String(m, "depth_source")) + "</b>, " +
                  Display(Find(m, "frames") ? *Find(m, "frames") : json()) + " frames</p>\n";
  std::vector<std::string> notes = in_.notes;
  if (in_.reference_kind != ReferenceKind::kNone && !aligned_.ok)
    notes.push_back("The trajectory could not be aligned to the " + ReferenceName() + " (" +
                    aligned_.message + "): it is plotted in its own world.");
  if (in_.reference_kind == ReferenceKind::kNone)
    notes.push_back("The sequence has no ground truth or reference trajectory: no ATE.");
  if (!notes.empty()) {
    o += "<div class=\"notes\">";
    for (const std::string& n : notes) o += "<p>" + Escape(n) + "</p>";
    o += "</div>\n";
  }
  return o + "</header>\n";
}

std::string Page::Summary() const {
  struct Row {
    const char* group;
    const char* label;
    const char* path;  // "t:" = timings.json
    double scale;
    const char* unit;
  };
  static constexpr Row kRows[] = {
      {"Trajectory", "ATE", "ate", 1, ""},  // shown only when null: not measured
      {"Trajectory", "ATE RMSE, first-frame aligned", "ate.first_frame.rmse", 1, "m"},
      {"Trajectory", "ATE RMSE, se3 aligned", "ate.se3.rmse", 1, "m"},
      {"Trajectory", "ATE mean (se3)", "ate.se3.mean", 1, "m"},
      {"Trajectory", "ATE median (se3)", "ate.se3.median", 1, "m"},
      {"Trajectory", "ATE max (se3)", "ate.se3.max", 1, "m"},
      {"Trajectory", "ATE pairs", "ate.se3.pairs", 1, ""},
      {"Trajectory", "RPE translation RMSE", "rpe.trans_rmse", 1, "m"},
      {"Trajectory", "RPE rotation RMSE", "rpe.rot_rmse_deg", 1, "deg"},
      {"Trajectory", "RPE delta", "rpe.delta", 1, ""},
      {"Trajectory", "RPE delta unit", "rpe.delta_unit", 1, ""},
      {"Reconstruction", "F-score (whole scene)", "reconstruction.fscore", 100, "%"},
      {"Reconstruction", "precision", "reconstruction.precision", 100, "%"},
      {"Reconstruction", "recall", "reconstruction.recall", 100, "%"},
      {"Reconstruction", "threshold", "reconstruction.threshold", 1, "m"},
      {"Reconstruction", "accuracy (mean)", "reconstruction.accuracy_mean", 1, "m"},
      {"Reconstruction", "completion (mean)", "reconstruction.completion_mean", 1, "m"},
      {"Reconstruction", "F-score (observed part)", "reconstruction_observed.fscore", 100, "%"},
      {"Reconstruction", "points", "reconstruction.est_points", 1, ""},
      {"Tracking", "frames", "tracking.frames", 1, ""},
      {"Tracking", "LOST frames", "tracking.lost_frames", 1, ""},
      {"Tracking", "re-localised frames", "tracking.relocalized_frames", 1, ""},
      {"Tracking", "weak-view frames", "tracking.weak_frames", 1, ""},
      {"Tracking", "keyframes", "tracking.keyframes", 1, ""},
      {"Tracking", "mean anchors", "tracking.mean_anchor_count", 1, ""},
      {"Tracking", "converged", "tracking.converged_fraction", 100, "%"},
      {"Map", "kind", "map.kind", 1, ""},
      {"Map", "Gaussians", "map.gaussians", 1, ""},
      {"Map", "PSNR", "map.psnr", 1, "dB"},
      {"Map", "SSIM", "map.ssim", 1, ""},
      {"Backend", "enabled", "backend.enabled", 1, ""},
      {"Backend", "keyframes", "backend.keyframes", 1, ""},
      {"Backend", "loops", "backend.loops", 1, ""},
      {"Runtime", "total", "t:total_s", 1, "s"},
      {"Runtime", "tracking", "t:tracking_fps", 1, "frames/s"},
      {"Runtime", "threads", "t:threads", 1, ""},
      {"Runtime", "peak memory", "t:peak_rss_mb", 1, "MB"},
  };
  std::string o = "<section id=\"summary\"><h2>Metrics</h2><div class=\"columns\">";
  std::string group;
  bool open = false;
  for (const Row& r : kRows) {
    const std::string path = r.path;
    const bool timing = path.rfind("t:", 0) == 0;
    const json* v = Find(timing ? in_.timings : in_.metrics, timing ? path.substr(2) : path);
    if (!v || v->is_object()) continue;
    if (group != r.group) {
      if (open) o += "</table>";
      // Column widths from <col>: a fixed layout takes them from the first row otherwise, here
      // the group's heading across all three.
      o += "<table class=\"metrics\"><colgroup><col class=\"label\"><col class=\"value\">"
           "<col class=\"key\"></colgroup><tr class=\"group\"><th colspan=\"3\">" +
           std::string(r.group) + "</th></tr>";
      group = r.group;
      open = true;
    }
    std::string value = Display(*v, r.scale);
    if (v->is_number() && *r.unit) value += std::string(" ") + r.unit;
    // Lengths in the unit that reads best: "0.92 mm", "2.4 cm", "2.67 m" (the files hold metres).
    if (v->is_number() && std::string(r.unit) == "m") value = Length(v->get<double>());
    o += "<tr><td>" + Escape(r.label) + "</td><td class=\"v\">" + Escape(value) +
         "</td><td class=\"k\">" + Escape(timing ? "timings." + path.substr(2) : path) +
         "</td></tr>";
  }
  if (open) o += "</table>";
  return o + "</div></section>\n";
}

std::string Page::TrajectorySection() {
  const auto project = [](const std::vector<SE3>& poses, const Vec3& a, const Vec3& b) {
    std::vector<Eigen::Vector2d> pts;
    for (const SE3& p : poses) pts.emplace_back(p.Translation().dot(a), p.Translation().dot(b));
    return pts;
  };
  // The side view looks across the longer horizontal extent.
  const auto extent = [&](const Vec3& axis) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto* v : {&ref_, &est_})
      for (const SE3& p : *v) {
        lo = std::min(lo, p.Translation().dot(axis));
        hi = std::max(hi, p.Translation().dot(axis));
      }
    return hi - lo;
  };
  const bool along_h1 = extent(basis_.h1) >= extent(basis_.h2);
  const Vec3 side = along_h1 ? basis_.h1 : basis_.h2;
  const std::string side_name = along_h1 ? basis_.h1_name : basis_.h2_name;

  const std::string ref_label = ReferenceName();
  const std::string est_label =
      aligned_.ok
          ? std::string("estimate (") +
                (in_.reference_kind == ReferenceKind::kGroundTruth ? "se3" : "first-frame") +
                " aligned)"
          : "estimate";
  const auto make = [&](const std::string& id, const std::string& title, const Vec3& a,
                        const Vec3& b, const std::string& an, const std::string& bn) {
    PlotSpec s;
    s.id = id;
    s.title = title;
    s.x_label = an + " [m]";
    s.y_label = bn + " [m]";
    s.width = kHalfWidth;
    s.height = 470;
    s.equal_aspect = true;
    // Wider than the estimate: where the two coincide the reference shows as its border.
    if (!ref_.empty())
      s.series.push_back(Line(ref_label, kReferenceColor, project(ref_, a, b), 3.5));
    s.series.push_back(Line(est_label, kEstimateColor, project(est_, a, b), 1.6));
    const std::vector<Eigen::Vector2d> e = project(est_, a, b);
    if (!e.empty()) {
      s.markers.push_back({e.front(), "#222", Marker::kCircle, 4.5, "start"});
      s.markers.push_back({e.back(), "#222", Marker::kSquare, 4, "end"});
    }
    for (size_t row : lost_rows_)
      s.markers.push_back(
          {e[row], kLostColor, Marker::kCross, 3.5,
           "LOST frame " + Display(Find(in_.frames[row], "frame") ? *Find(in_.frames[row], "frame")
                                                                  : json(row))});
    s.legend_extra.push_back("\u25CF start  \u25A0 end");
    if (!lost_rows_.empty())
      s.legend_extra.push_back("\u00D7 LOST (" + std::to_string(lost_rows_.size()) + ")");
    return s;
  };
  std::string o = "<section id=\"trajectory\"><h2>Trajectory</h2><div class=\"row\">";
  o += "<figure>" +
       Plot(make("plot-top", "top-down (seen from " + Signed(basis_.up_name) + ")", basis_.h1,
                 basis_.h2, basis_.h1_name, basis_.h2_name)) +
       "</figure>";
  o += "<figure>" +
       Plot(make("plot-side", "side (" + side_name + " against " + basis_.up_name + ")", side,
                 basis_.up, side_name, basis_.up_name + " (up)")) +
       "</figure></div>\n<p class=\"hint\">";
  if (aligned_.ok)
    o += "The estimate is shown in the " + ReferenceName() + "'s world, aligned " +
         (in_.reference_kind == ReferenceKind::kGroundTruth
              ? "rigidly (se3, Horn) as metrics.json's ate.se3"
              : "at the first associated pose") +
         "; the " + ReferenceName() + " is shown at the " + std::to_string(aligned_.primary.pairs) +
         " poses associated with the run's frames. ";
  o += basis_.snapped
           ? "Up is the world's " + basis_.up_name +
                 " axis (the cameras' mean up lies within 30° of it)."
           : std::string(
                 "Up is the cameras' mean up (no world axis within 30° of it); a is the main "
                 "horizontal direction of the motion, b = up × a.");
  return o + "</p></section>\n";
}

std::string Page::AteSection() {
  std::string o =
      "<section id=\"ate\"><h2>" +
      std::string(in_.reference_kind == ReferenceKind::kReference ? "Gap to the reference over time"
                                                                  : "ATE over time") +
      "</h2>";
  if (!aligned_.ok) {
    o += "<p>Not measured: " +
         Escape(in_.reference_kind == ReferenceKind::kNone ? "the sequence has no ground truth."
                                                           : aligned_.message) +
         "</p>";
    // The plot is there all the same, so that every report has the same parts.
    PlotSpec s;
    s.id = "plot-ate";
    s.title = "translation error";
    s.x_label = "time [s]";
    s.y_label = "error";
    s.width = kFullWidth;
    s.height = 200;
    o += Plot(s);
    return o + "</section>\n";
  }
  double top = 0;
  for (double e : aligned_.primary.errors) top = std::max(top, e);
  if (aligned_.has_first_frame)
    for (double e : aligned_.first_frame.errors) top = std::max(top, e);
  const Unit u = LengthUnit(top);
  const double scale = u.scale;
  const std::string unit = u.name;
  const double t0 = in_.estimate.front().timestamp;
  const auto series = [&](const eval::AteResult& r) {
    std::vector<Eigen::Vector2d> pts;
    for (size_t k = 0; k < r.matches.size(); ++k)
      pts.emplace_back(in_.estimate[static_cast<size_t>(r.matches[k].b)].timestamp - t0,
                       r.errors[k] * scale);
    return pts;
  };
  PlotSpec s;
  s.id = "plot-ate";
  s.title = in_.reference_kind == ReferenceKind::kGroundTruth
                ? "translation error against ground truth"
                : "translation gap to the reference (first-frame aligned)";
  s.x_label = "time since the first frame [s]";
  s.y_label = "error [" + unit + "]";
  s.width = kFullWidth;
  s.height = 290;
  s.y_from_zero = true;
  const eval::AteResult& p = aligned_.primary;
  const std::string pname =
      in_.reference_kind == ReferenceKind::kGroundTruth ? "se3 aligned" : "first-frame aligned";
  s.series.push_back(Line(pname + " (RMSE " + FormatNumber(p.rmse * scale) + " " + unit + ")",
                          kEstimateColor, series(p), 1.6));
  if (aligned_.has_first_frame)
    s.series.push_back(Line("first-frame aligned (RMSE " +
                                FormatNumber(aligned_.first_frame.rmse * scale) + " " + unit + ")",
                            kFirstFrameColor, series(aligned_.first_frame), 1.4));
  const double t1 = in_.estimate.back().timestamp - t0;
  s.series.push_back(Line("", kEstimateColor,
                          {Eigen::Vector2d(0, p.rmse * scale), Eigen::Vector2d(t1, p.rmse * scale)},
                          1.0, "5 4"));
  // LOST frames as bands half a frame wide on either side.
  const double half =
      in_.estimate.size() > 1 ? 0.5 * t1 / static_cast<double>(in_.estimate.size() - 1) : 0.01;
  for (size_t row : lost_rows_) {
    const double t = in_.estimate[row].timestamp - t0;
    s.bands.push_back({t - half, t + half, "#f6d0d0"});
  }
  if (!lost_rows_.empty()) s.legend_extra.push_back("red bands: LOST frames");
  o += Plot(s);
  o += "<p class=\"hint\">Dashed: the RMSE. Errors per associated pose pair, as " +
       std::string(in_.reference_kind == ReferenceKind::kGroundTruth
                       ? "metrics.json's ate.se3 and ate.first_frame measure them"
                       : "nslslam eval gap measures them") +
       ".</p>";
  return o + "</section>\n";
}

std::string Page::RuntimeSection() {
  const json& t = in_.timings;
  std::string o = "<section id=\"runtime\"><h2>Runtime</h2>";
  if (!t.is_object()) return o + "<p>No timings.json.</p></section>\n";
  // The stages in pipeline order; any other *_s the run adds comes after them.
  std::vector<std::string> order = {"load_s",    "depth_s",          "tracking_s",   "map_s",
                                    "backend_s", "reconstruction_s", "evaluation_s", "write_s"};
  for (auto it = t.begin(); it != t.end(); ++it) {
    const std::string& k = it.key();
    if (k.size() > 2 && k.compare(k.size() - 2, 2, "_s") == 0 && k != "total_s" &&
        k != "pipeline_s" && std::find(order.begin(), order.end(), k) == order.end())
      order.push_back(k);
  }
  std::vector<Bar> stages;
  for (const std::string& k : order) {
    const double v = Number(t, k);
    if (std::isfinite(v)) stages.push_back({k.substr(0, k.size() - 2), v, "#4a7ab5", ""});
  }
  const double frames = Number(t, "frames"), pipeline = Number(t, "pipeline_s");
  o += "<div class=\"row\"><figure>" +
       Bars("plot-stages", "wall time per stage", "s", stages, kHalfWidth);
  o += "<figcaption>" + FormatNumber(frames) + " frames: the pipeline " + FormatNumber(pipeline) +
       " s (" + FormatNumber(frames / pipeline) + " frames/s), tracking " +
       FormatNumber(Number(t, "tracking_fps")) + " frames/s, the command " +
       FormatNumber(Number(t, "total_s")) + " s on " + FormatNumber(Number(t, "threads")) +
       " threads. Stages on other threads (the backend, the mapper) overlap the frame loop."
       "</figcaption></figure>";
  std::vector<Bar> sub;
  for (const char* k : {"source", "target", "anchors", "align", "total"}) {
    const double v = Number(t, std::string("tracking_ms_per_frame.") + k);
    if (std::isfinite(v))
      sub.push_back({k, v, std::string(k) == "total" ? "#2b5d8e" : "#7fa7d1", ""});
  }
  o += "<figure>" + Bars("plot-tracking-ms", "tracking per frame", "ms", sub, kHalfWidth) +
       "<figcaption>The tracker's steps, mean per frame.</figcaption></figure>";
  const json* growth = Find(t, "map_growth");
  if (growth && growth->is_array() && growth->size() >= 2) {
    PlotSpec s;
    s.id = "plot-map-growth";
    s.title = "map size";
    s.x_label = "frame";
    s.y_label = "Gaussians";
    s.width = kHalfWidth;
    s.height = 260;
    s.y_from_zero = true;
    Series all = Line("map", "#4a7ab5", {}), target = Line("tracking target", "#e6550d", {}, 1.4);
    for (const json& g : *growth) {
      all.points.emplace_back(Number(g, "frame"), Number(g, "gaussians"));
      target.points.emplace_back(Number(g, "frame"), Number(g, "target_gaussians"));
    }
    s.series = {all, target};
    o += "<figure>" + Plot(s) + "<figcaption>Sampled at every keyframe.</figcaption></figure>";
  }
  return o + "</div></section>\n";
}

std::string Page::FramesSection() const {
  std::string o = "<section id=\"frames\"><h2>Frames</h2>";
  if (in_.images.empty())
    return o + "<p>No frames (the sequence was not available).</p></section>\n";
  // Depth with 0 as NaN (missing), the error where both depths exist; shared colour scales.
  struct Maps {
    ImageF32 depth, error;
    double valid = kNaN, mae = kNaN, compared = kNaN;
  };
  std::vector<Maps> maps(in_.images.size());
  std::vector<const ImageF32*> depths, errors;
  const auto nan_for_zero = [](const DepthImage& d) {
    ImageF32 out = d;
    for (float& v : out.pixels())
      if (!(v > 0)) v = std::numeric_limits<float>::quiet_NaN();
    return out;
  };
  const bool depth_is_gt = String(in_.metrics, "depth_source") == "gt";
  for (size_t i = 0; i < in_.images.size(); ++i) {
    const ReportFrame& f = in_.images[i];
    Maps& m = maps[i];
    if (f.depth.empty()) continue;
    m.depth = nan_for_zero(f.depth);
    size_t valid = 0;
    for (float v : m.depth.pixels()) valid += std::isfinite(v) ? 1 : 0;
    m.valid = static_cast<double>(valid) / static_cast<double>(m.depth.size());
    depths.push_back(&m.depth);
    if (f.depth_gt.empty() || depth_is_gt) continue;
    Require(f.depth_gt.SameSize(f.depth), "report: frame ", f.index, ": depth ", f.depth.width(),
            "x", f.depth.height(), " and ground-truth depth ", f.depth_gt.width(), "x",
            f.depth_gt.height(), " differ in size");
    m.error.Reset(f.depth.width(), f.depth.height(), std::numeric_limits<float>::quiet_NaN());
    double sum = 0;
    size_t n = 0, gt_valid = 0;
    for (size_t k = 0; k < m.error.size(); ++k) {
      const float d = f.depth.data()[k], g = f.depth_gt.data()[k];
      gt_valid += g > 0 ? 1 : 0;
      if (!(d > 0 && g > 0)) continue;
      m.error.data()[k] = std::abs(d - g);
      sum += std::abs(d - g);
      ++n;
    }
    m.mae = n ? sum / static_cast<double>(n) : kNaN;
    m.compared = gt_valid ? static_cast<double>(n) / static_cast<double>(gt_valid) : kNaN;
    errors.push_back(&m.error);
  }
  const double dlo = depths.empty() ? 0 : Quantile(depths, 0.02);
  const double dhi = depths.empty() ? 1 : Quantile(depths, 0.98);
  double ehi = errors.empty() ? kNaN : Quantile(errors, 0.95);
  if (!(ehi > 1e-3)) ehi = 1e-3;  // a scale of at least a millimetre
  const Unit eu = LengthUnit(ehi);
  const int legend_width = 360;
  o += "<p>IR-left as recorded; depth: what the run used (source <b>" +
       Escape(String(in_.metrics, "depth_source")) +
       "</b>), in the RGB camera; error: |depth \u2212 ground-truth depth| where both have depth. "
       "One colour scale for all frames; white: no value.</p><div class=\"row\">";
  if (!depths.empty())
    o += "<figure>" +
         ColorBarSvg("depth-scale", ColorMapStops(ColorMap::kTurbo, 16), dlo, dhi, "m",
                     legend_width) +
         "<figcaption>depth [m] (2nd to 98th percentile)</figcaption></figure>";
  if (!errors.empty()) {
    o += "<figure>" +
         ColorBarSvg("error-scale", ColorMapStops(ColorMap::kViridis, 16), 0, ehi * eu.scale,
                     eu.name, legend_width) +
         "<figcaption>depth error [" + std::string(eu.name) +
         "] (0 to the 95th percentile, larger errors saturate)</figcaption></figure>";
  }
  o += "</div><table class=\"frames\"><colgroup><col style=\"width:10%\"><col><col><col>"
       "</colgroup><tr><th>frame</th><th>IR-left</th><th>depth</th><th>error vs ground "
       "truth</th></tr>";
  const auto img = [](const std::string& png, const std::string& alt) {
    return "<img src=\"data:image/png;base64," + Base64(png) + "\" alt=\"" + Escape(alt) + "\">";
  };
  for (size_t i = 0; i < in_.images.size(); ++i) {
    const ReportFrame& f = in_.images[i];
    const Maps& m = maps[i];
    const std::string n = std::to_string(f.index);
    char stamp[32];
    std::snprintf(stamp, sizeof(stamp), "%.3f", f.timestamp);
    o += "<tr><td class=\"caption\">frame " + n + "<br>t = " + stamp + " s" +
         (f.note.empty() ? "" : "<br>" + Escape(f.note)) + "</td><td>";
    o += f.ir_left.empty() ? "<span class=\"caption\">no IR-left image</span>"
                           : img(GrayPng(f.ir_left, opt_.image_width), "IR-left, frame " + n);
    o += "</td><td>";
    if (m.depth.empty()) {
      o += "<span class=\"caption\">no depth</span>";
    } else {
      o += img(ColorMappedPng(m.depth, dlo, dhi, ColorMap::kTurbo, opt_.image_width),
               "depth, frame " + n);
      o += "<span class=\"caption\">valid " + FormatNumber(100 * m.valid) + " %</span>";
    }
    o += "</td><td>";
    if (m.error.empty()) {
      o += std::string("<span class=\"caption\">") +
           (depth_is_gt ? "the run's depth is the ground truth"
                        : "no ground-truth depth to compare with") +
           "</span>";
    } else {
      o += img(ColorMappedPng(m.error, 0, ehi, ColorMap::kViridis, opt_.image_width),
               "depth error, frame " + n);
      o += "<span class=\"caption\">MAE " + FormatNumber(m.mae * eu.scale) + " " + eu.name +
           " over " + FormatNumber(100 * m.compared) + " % of the ground-truth pixels</span>";
    }
    o += "</td></tr>";
  }
  return o + "</table></section>\n";
}

// Appends "x,y,z," of each position relative to `origin`, at 0.1 mm.
void AppendXyz(const std::vector<Vec3>& ps, const Vec3& origin, std::string* out) {
  char buf[96];
  for (const Vec3& p : ps) {
    const Vec3 d = p - origin;
    std::snprintf(buf, sizeof(buf), "%s%.4f,%.4f,%.4f", out->size() > 1 ? "," : "", d.x(), d.y(),
                  d.z());
    *out += buf;
  }
}

std::string Page::ViewSection() const {
  // The points in the reference's world (the estimate's alignment), a fixed-seed subset.
  const io::PointCloud& cloud = in_.reconstruction;
  const size_t total = cloud.size();
  std::vector<size_t> pick(total);
  std::iota(pick.begin(), pick.end(), size_t{0});
  const size_t n = std::min(total, static_cast<size_t>(opt_.max_points));
  if (n < total) {
    std::mt19937_64 rng(20240601);
    for (size_t i = 0; i < n; ++i) {
      std::uniform_int_distribution<size_t> u(i, total - 1);
      std::swap(pick[i], pick[u(rng)]);
    }
    pick.resize(n);
    std::sort(pick.begin(), pick.end());
  }
  const SE3 g = aligned_.ok ? aligned_.primary.gt_from_est : SE3();
  std::vector<Vec3> pts;
  pts.reserve(n);
  for (size_t i : pick) {
    const Vec3 p = g * cloud.points[i].cast<double>();
    Require(p.allFinite(), "report: reconstruction point ", i, " is not finite");
    pts.push_back(p);
  }
  std::vector<Vec3> est, ref;
  for (const SE3& p : est_) est.push_back(p.Translation());
  for (const SE3& p : ref_) ref.push_back(p.Translation());
  // The view's centre and size: the trajectories and the bulk of the points (2nd to 98th
  // percentile per axis, so that a few stray points do not shrink the scene to a dot).
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto* v : {&est, &ref})
    for (const Vec3& p : *v) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  if (!pts.empty()) {
    for (int k = 0; k < 3; ++k) {
      std::vector<double> c(pts.size());
      for (size_t i = 0; i < pts.size(); ++i) c[i] = pts[i][k];
      const size_t a = c.size() / 50, b = c.size() - 1 - c.size() / 50;
      std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(a), c.end());
      lo[k] = std::min(lo[k], c[a]);
      std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(b), c.end());
      hi[k] = std::max(hi[k], c[b]);
    }
  }
  if (!(lo.array() <= hi.array()).all()) lo = hi = Vec3::Zero();
  const Vec3 origin = 0.5 * (lo + hi);
  const double radius = std::max(0.5 * (hi - lo).norm(), 0.05);

  std::string positions(n * 3 * sizeof(float), '\0'), colors(n * 3, '\0');
  // Without colours the points are coloured by height.
  const bool has_colors = cloud.colors.size() == total;
  double zlo = std::numeric_limits<double>::infinity(), zhi = -zlo;
  for (const Vec3& p : pts)
    zlo = std::min(zlo, p.dot(basis_.up)), zhi = std::max(zhi, p.dot(basis_.up));
  const std::vector<std::string> ramp = ColorMapStops(ColorMap::kViridis, 64);
  for (size_t i = 0; i < n; ++i) {
    // Float32 in the machine's byte order, which is little-endian on every platform nslslam
    // builds for, as the page's Float32Array reads it.
    const float xyz[3] = {static_cast<float>(pts[i].x() - origin.x()),
                          static_cast<float>(pts[i].y() - origin.y()),
                          static_cast<float>(pts[i].z() - origin.z())};
    std::memcpy(&positions[i * 12], xyz, sizeof(xyz));
    if (has_colors) {
      for (int c = 0; c < 3; ++c)
        colors[i * 3 + static_cast<size_t>(c)] =
            static_cast<char>(cloud.colors[pick[i]][static_cast<size_t>(c)]);
    } else {
      const double t = zhi > zlo ? (pts[i].dot(basis_.up) - zlo) / (zhi - zlo) : 0.5;
      const std::string& hex = ramp[static_cast<size_t>(std::lround(t * 63))];
      for (int c = 0; c < 3; ++c)
        colors[i * 3 + static_cast<size_t>(c)] = static_cast<char>(
            std::stoi(hex.substr(1 + 2 * static_cast<size_t>(c), 2), nullptr, 16));
    }
  }
  std::string est_xyz = "[", ref_xyz = "[";
  AppendXyz(est, origin, &est_xyz);
  AppendXyz(ref, origin, &ref_xyz);
  const Vec3& up = basis_.up;
  // The first view looks the way the cameras looked on average (horizontally), from behind them.
  Vec3 forward = Vec3::Zero();
  for (const SE3& p : est_) forward += p.Rotation().col(2);
  forward -= forward.dot(up) * up;
  forward = forward.norm() > 1e-6 ? forward.normalized() : basis_.h1;
  char head[320];
  std::snprintf(head, sizeof(head),
                "{\"up\":[%.6f,%.6f,%.6f],\"forward\":[%.6f,%.6f,%.6f],\"target\":[0,0,0],"
                "\"radius\":%.4f,\"points\":%zu,\"points_total\":%zu,",
                up.x(), up.y(), up.z(), forward.x(), forward.y(), forward.z(), radius, n, total);
  const std::string data =
      std::string(head) + "\"estimate\":" + est_xyz + "],\"reference\":" + ref_xyz + "]}";

  std::string o = "<section id=\"view3d\"><h2>3D view</h2><div id=\"view3d-canvas\"></div>";
  o += "<p class=\"hint\"><span class=\"swatch\" style=\"background:#ff7a1a\"></span>estimate";
  if (!ref.empty())
    o += "<span class=\"swatch\" style=\"background:#4aa3ff\"></span>" + Escape(ReferenceName());
  o += " (a dot at the start); points: the reconstruction (" + std::to_string(n) + " of " +
       std::to_string(total) + (has_colors ? "" : ", coloured by height") +
       "). Drag to orbit, right-drag or shift-drag to pan, wheel to zoom, double-click to "
       "reset.</p>";
  o += "<script type=\"application/json\" id=\"view-data\">" + ScriptSafeJson(data) + "</script>\n";
  o += "<script type=\"text/plain\" id=\"view-points\">" + Base64(positions) + "</script>\n";
  o += "<script type=\"text/plain\" id=\"view-colors\">" + Base64(colors) + "</script>\n";
  return o + "</section>\n";
}

std::string Page::AllValuesSection() const {
  std::string o = "<section id=\"all-values\"><h2>All values</h2>";
  for (const auto& [name, j] : {std::pair<std::string, const json*>{"metrics.json", &in_.metrics},
                                {"timings.json", &in_.timings}}) {
    if (!j->is_object()) continue;
    std::vector<std::pair<std::string, std::string>> rows;
    Flatten(*j, "", &rows);
    o += "<details><summary>" + name + " (" + std::to_string(rows.size()) +
         " values)</summary><table class=\"metrics all\">";
    for (const auto& [k, v] : rows)
      o += "<tr><td class=\"k\">" + Escape(k) + "</td><td class=\"v\">" + Escape(v) + "</td></tr>";
    o += "</table></details>";
  }
  return o + "</section>\n";
}

// Installed before anything else runs: any script error or rejected promise marks the page.
constexpr const char kErrorHandlers[] =
    "window.__reportError=null;"
    "window.__reportFail=function(m){if(window.__reportError)return;"
    "window.__reportError=String(m);var s=document.getElementById('report-status');"
    "if(s)s.textContent='error: '+window.__reportError;};"
    "window.addEventListener('error',function(e){window.__reportFail(e.message||'script error');});"
    "window.addEventListener('unhandledrejection',function(e){"
    "window.__reportFail(e.reason&&e.reason.message?e.reason.message:String(e.reason));});";

std::string Page::Html() {
  const std::string_view three = embedded::ThreeJs();
  // The library goes into a text element verbatim; only these would end it early.
  Require(!ContainsNoCase(three, "</script") && !ContainsNoCase(three, "<!--"),
          "report: the embedded three.js contains '</script' or '<!--' and cannot be inlined");
  const std::string body = Header() + Summary() + TrajectorySection() + AteSection() +
                           RuntimeSection() + FramesSection() + ViewSection() + AllValuesSection();
  std::string o;
  o.reserve(body.size() + three.size() + 16384);
  o += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
       "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
       "<meta name=\"generator\" content=\"nslslam\">\n<title>nslslam report: " +
       Escape(in_.title) + "</title>\n<script>" + kErrorHandlers + "</script>\n<style>\n";
  o += embedded::ReportCss();
  o += "</style>\n</head>\n<body data-plots=\"" + std::to_string(plots_) +
       "\">\n<div id=\"report-status\">pending</div>\n<main>\n";
  o += body;
  o += "<footer><p>Written by nslslam. The 3D view uses three.js r160 (MIT licence), carried in "
       "this file.</p><details><summary>three.js licence</summary><pre>";
  o += Escape(std::string(embedded::ThreeLicense()));
  o += "</pre></details></footer>\n</main>\n<script type=\"text/plain\" id=\"three-src\">";
  o += three;
  o += "</script>\n<script type=\"module\">\n";
  o += embedded::ReportJs();
  o += "</script>\n</body>\n</html>\n";
  return o;
}

}  // namespace

std::string HtmlReport(const ReportInput& input, const ReportOptions& options) {
  options.Validate();
  Page page(input, options);
  return page.Html();
}

void WriteHtmlReport(const ReportInput& input, const std::string& path,
                     const ReportOptions& options) {
  io::WriteFileAtomically(path, HtmlReport(input, options));
}

}  // namespace nsl::report
