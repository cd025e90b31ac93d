// report.html from a small synthetic run: the page's structure (every plot, the frames, the 3D
// view's data, three.js inlined byte for byte, nothing fetched from elsewhere), its numbers and its
// failures. tests/report/chromium_check.sh loads a real run's page in a browser.

#include "nslslam/report/html_report.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>
#include <sstream>

#include "test_util.h"

namespace nsl::report {
namespace {

// The text of the element <TAG ... id="ID"...>...</TAG>, "" when absent.
std::string ElementText(const std::string& html, const std::string& id, const std::string& tag) {
  const size_t at = html.find("id=\"" + id + "\"");
  if (at == std::string::npos) return "";
  const size_t start = html.find('>', at) + 1;
  const size_t end = html.find("</" + tag + ">", start);
  return html.substr(start, end - start);
}

int Count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t p = text.find(needle); p != std::string::npos; p = text.find(needle, p + 1)) ++n;
  return n;
}

std::string DecodeBase64(const std::string& in) {
  std::string out;
  int bits = 0;
  uint32_t acc = 0;
  for (const char c : in) {
    const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    const char* p = std::strchr(table, c);
    if (c == '=' || c == 0 || p == nullptr) continue;
    acc = acc << 6 | static_cast<uint32_t>(p - table);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out += static_cast<char>(acc >> bits & 0xff);
    }
  }
  return out;
}

// A camera circling in a z-up world, looking outwards and level (OpenCV frame: y down = -z).
Trajectory Circle(int n) {
  Trajectory t;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    const Vec3 forward(std::cos(a), std::sin(a), 0), down(0, 0, -1);
    Mat3 r;
    r.col(0) = down.cross(forward);
    r.col(1) = down;
    r.col(2) = forward;
    t.push_back({i / 30.0, SE3(r, Vec3(std::cos(a), std::sin(a), 1.5 + 0.05 * std::sin(3 * a)))});
  }
  return t;
}

DepthImage Ramp(int w, int h, double base) {
  DepthImage d(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      d(x, y) = (x + y) % 9 == 0 ? 0.f : static_cast<float>(base + 0.01 * x);
  return d;
}

ReportInput SyntheticInput() {
  ReportInput in;
  in.title = "/runs/<synthetic>";
  in.reference = Circle(40);
  in.reference_kind = ReferenceKind::kGroundTruth;
  // The estimate in another world (a rigid offset) with a small wobble: se3 alignment undoes the
  // offset, the wobble is the error.
  const SE3 offset = SE3::Rot(Vec3(0, 0, 0.3)) * SE3::Trans(0.5, -0.2, 0.1);
  for (size_t i = 0; i < in.reference.size(); ++i) {
    SE3 p = in.reference[i].world_from_cam;
    p = SE3(p.Quaternion(), p.Translation() + Vec3(0.01 * std::sin(0.7 * i), 0.0, 0.005));
    in.estimate.push_back({in.reference[i].timestamp, offset * p});
  }
  in.ate = eval::AteOptions{};
  in.metrics = {{"complete", true},
                {"sequence", "/data/seq"},
                {"format", "nslslam-sl"},
                {"depth_source", "sgm"},
                {"frames", 40},
                {"ate", {{"se3", {{"rmse", 0.0123}, {"pairs", 40}}}}},
                {"tracking", {{"frames", 40}, {"lost_frames", 1}, {"status", {"ok", "lost"}}}},
                {"reconstruction", {{"fscore", 0.875}, {"accuracy_mean", nullptr}}}};
  in.timings = {{"frames", 40},
                {"threads", 2},
                {"total_s", 3.0},
                {"pipeline_s", 2.0},
                {"load_s", 0.2},
                {"depth_s", 0.5},
                {"tracking_s", 1.0},
                {"map_s", 0.1},
                {"tracking_fps", 40.0},
                {"tracking_ms_per_frame", {{"source", 4}, {"align", 6}, {"total", 12}}},
                {"map_growth",
                 {{{"frame", 0}, {"gaussians", 100}, {"target_gaussians", 90}},
                  {{"frame", 10}, {"gaussians", 300}, {"target_gaussians", 200}}}}};
  in.frames = nlohmann::json::array();
  for (int i = 0; i < 40; ++i)
    in.frames.push_back({{"frame", i}, {"status", i == 17 ? "lost" : "ok"}});
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 5000; ++i) {
    const double a = M_PI * u(rng);
    in.reconstruction.points.emplace_back(static_cast<float>(2 * std::cos(a)),
                                          static_cast<float>(2 * std::sin(a)),
                                          static_cast<float>(1.5 + u(rng)));
    in.reconstruction.colors.push_back({static_cast<uint8_t>(i % 256), 128, 40});
  }
  for (int index : {0, 20, 39}) {
    ReportFrame f;
    f.index = index;
    f.timestamp = index / 30.0;
    f.ir_left.Reset(64, 48);
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 64; ++x) f.ir_left(x, y) = static_cast<uint8_t>((x * 7 + y * 3) % 256);
    f.depth = Ramp(64, 48, 1.0);
    f.depth_gt = Ramp(64, 48, 1.03);
    in.images.push_back(f);
  }
  return in;
}

TEST(HtmlReport, HasEveryPartAndNothingFromElsewhere) {
  const std::string html = HtmlReport(SyntheticInput());
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_NE(html.find("<div id=\"report-status\">pending</div>"), std::string::npos);
  // The page's script compares the plots it finds with data-plots.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(html, m, std::regex("data-plots=\"(\\d+)\"")));
  const int plots = std::stoi(m[1]);
  EXPECT_EQ(Count(html, "<svg class=\"plot"), plots);
  for (const char* id :
       {"plot-top", "plot-side", "plot-ate", "plot-stages", "plot-tracking-ms", "plot-map-growth"})
    EXPECT_NE(html.find(std::string("id=\"") + id + "\""), std::string::npos) << id;
  EXPECT_EQ(plots, 6);
  for (const char* section :
       {"summary", "trajectory", "ate", "runtime", "frames", "view3d", "all-values"})
    EXPECT_NE(html.find(std::string("<section id=\"") + section + "\""), std::string::npos)
        << section;
  // Both trajectories and the LOST frame are drawn.
  EXPECT_NE(html.find("data-label=\"ground truth\""), std::string::npos);
  EXPECT_NE(html.find("data-label=\"estimate (se3 aligned)\""), std::string::npos);
  EXPECT_NE(html.find("LOST frame 17"), std::string::npos);
  // z is up in this world, so the top-down view is x-y.
  EXPECT_NE(html.find("top-down (seen from +z)"), std::string::npos);

  // three.js inlined byte for byte, the page's module script after it.
  const std::string three =
      test::ReadText(test::SourceDir() + "/third_party/three/three.module.min.js");
  ASSERT_GT(three.size(), 500000u);
  EXPECT_EQ(ElementText(html, "three-src", "script"), three);
  EXPECT_NE(html.find("<script type=\"module\">"), std::string::npos);

  // Nothing is fetched: outside three.js, every src is a data: URI, no href leaves the page, and
  // every url() is a fragment.
  std::string page = html;
  page.erase(page.find(three), three.size());
  EXPECT_EQ(Count(page, "src=\""), Count(page, "src=\"data:image/png;base64,"));
  EXPECT_EQ(Count(page, "href="), 0);
  EXPECT_EQ(Count(page, "url("), Count(page, "url(#"));
  EXPECT_EQ(Count(page, "<link"), 0);
  EXPECT_EQ(Count(page, "@import"), 0);
}

TEST(HtmlReport, FramesAreColourMappedPngs) {
  const std::string html = HtmlReport(SyntheticInput());
  // IR, depth and error for each of the 3 frames.
  EXPECT_EQ(Count(html, "<img src=\"data:image/png;base64,"), 9);
  const size_t at = html.find("data:image/png;base64,") + 22;
  const std::string png = DecodeBase64(html.substr(at, html.find('"', at) - at));
  EXPECT_EQ(png.substr(0, 8), "\x89PNG\r\n\x1a\n");
  EXPECT_NE(html.find("depth-scale-gradient"), std::string::npos);
  EXPECT_NE(html.find("error-scale-gradient"), std::string::npos);
  // The error is 3 cm wherever both depths exist.
  EXPECT_TRUE(std::regex_search(html, std::regex("MAE 3(\\.00)? cm")));
}

TEST(HtmlReport, ViewDataHoldsTheSubsampledCloudAndTheTrajectories) {
  ReportOptions options;
  options.max_points = 1000;
  const ReportInput in = SyntheticInput();
  const std::string html = HtmlReport(in, options);
  const nlohmann::json data = nlohmann::json::parse(ElementText(html, "view-data", "script"));
  EXPECT_EQ(data["points"].get<int>(), 1000);
  EXPECT_EQ(data["points_total"].get<int>(), 5000);
  EXPECT_EQ(data["estimate"].size(), 3 * in.estimate.size());
  EXPECT_EQ(data["reference"].size(), 3 * in.reference.size());
  EXPECT_NEAR(data["up"][2].get<double>(), 1.0, 1e-9);
  EXPECT_GT(data["radius"].get<double>(), 1.0);
  EXPECT_EQ(DecodeBase64(ElementText(html, "view-points", "script")).size(), 1000u * 12);
  EXPECT_EQ(DecodeBase64(ElementText(html, "view-colors", "script")).size(), 1000u * 3);
  // The aligned estimate lies on the ground truth (within the wobble), both relative to the
  // view's origin.
  double worst = 0;
  for (size_t i = 0; i < data["estimate"].size(); ++i)
    worst = std::max(
        worst, std::abs(data["estimate"][i].get<double>() - data["reference"][i].get<double>()));
  EXPECT_LT(worst, 0.03);
  // Deterministic: the same input gives the same page.
  EXPECT_EQ(HtmlReport(in, options), html);
}

TEST(HtmlReport, ShowsTheRunsMetrics) {
  const std::string html = HtmlReport(SyntheticInput());
  EXPECT_NE(html.find("1.23 cm"), std::string::npos);       // ate.se3.rmse
  EXPECT_NE(html.find("87.50 %"), std::string::npos);       // reconstruction.fscore
  EXPECT_NE(html.find("not measured"), std::string::npos);  // a null
  EXPECT_NE(html.find("ate.se3.rmse"), std::string::npos);
  EXPECT_NE(html.find("se3 aligned (RMSE "), std::string::npos);
  EXPECT_NE(html.find("first-frame aligned (RMSE "), std::string::npos);
  // The title is text, not markup.
  EXPECT_NE(html.find("/runs/&lt;synthetic&gt;"), std::string::npos);
  EXPECT_EQ(html.find("<synthetic>"), std::string::npos);
}

TEST(HtmlReport, WithoutGroundTruthEveryPlotIsStillThere) {
  ReportInput in = SyntheticInput();
  in.reference.clear();
  in.reference_kind = ReferenceKind::kNone;
  in.images.clear();
  in.reconstruction = {};
  in.timings = nullptr;
  const std::string html = HtmlReport(in);
  EXPECT_NE(html.find("no ground truth"), std::string::npos);
  for (const char* id : {"plot-top", "plot-side", "plot-ate"})
    EXPECT_NE(html.find(std::string("id=\"") + id + "\""), std::string::npos) << id;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(html, m, std::regex("data-plots=\"(\\d+)\"")));
  EXPECT_EQ(Count(html, "<svg class=\"plot"), std::stoi(m[1]));
  const nlohmann::json data = nlohmann::json::parse(ElementText(html, "view-data", "script"));
  EXPECT_EQ(data["points"].get<int>(), 0);
}

TEST(HtmlReport, AnAteNotMeasuredSaysSo) {
  ReportInput in = SyntheticInput();
  in.metrics["ate"] = nullptr;
  const std::string html = HtmlReport(in);
  EXPECT_NE(html.find("<tr><td>ATE</td><td class=\"v\">not measured</td>"), std::string::npos);
}

TEST(HtmlReport, AReferenceTrackerIsAlignedAtTheFirstPose) {
  ReportInput in = SyntheticInput();
  in.reference_kind = ReferenceKind::kReference;
  // A world with y down (OpenCV-like, as 7-Scenes'): the view from above is from -y.
  const SE3 y_down = SE3::Rot(Vec3(M_PI / 2, 0, 0));
  for (auto* t : {&in.reference, &in.estimate})
    for (StampedPose& p : *t) p.world_from_cam = y_down * p.world_from_cam;
  const std::string html = HtmlReport(in);
  EXPECT_NE(html.find("top-down (seen from \u2212y)"), std::string::npos);
  EXPECT_NE(html.find("Gap to the reference over time"), std::string::npos);
  EXPECT_NE(html.find("data-label=\"estimate (first-frame aligned)\""), std::string::npos);
}

TEST(HtmlReport, TrajectoryWithoutAssociatedPosesIsPlottedAlone) {
  ReportInput in = SyntheticInput();
  for (StampedPose& p : in.reference) p.timestamp += 100;  // nothing within max_dt
  const std::string html = HtmlReport(in);
  EXPECT_NE(html.find("could not be aligned"), std::string::npos);
  EXPECT_NE(html.find("data-label=\"estimate\""), std::string::npos);
}

TEST(HtmlReport, BadInputFailsNamingIt) {
  ReportInput in = SyntheticInput();
  in.images[1].depth_gt = Ramp(32, 24, 1.0);
  test::ExpectErrorContaining([&] { HtmlReport(in); }, {"frame 20", "differ in size"});
  ReportOptions o;
  o.max_points = -1;
  test::ExpectErrorContaining([&] { HtmlReport(SyntheticInput(), o); }, {"max_points"});
  o = {};
  o.image_width = 2;
  test::ExpectErrorContaining([&] { HtmlReport(SyntheticInput(), o); }, {"image_width"});
  in = SyntheticInput();
  in.reconstruction.points[7].x() = std::numeric_limits<float>::quiet_NaN();
  test::ExpectErrorContaining([&] { HtmlReport(in); }, {"reconstruction point 7"});
  const test::TempDir dir;
  test::ExpectErrorContaining(
      [&] { WriteHtmlReport(SyntheticInput(), dir / "missing/report.html"); },
      {"missing/report.html"});
}

TEST(HtmlReport, WritesTheFile) {
  const test::TempDir dir;
  WriteHtmlReport(SyntheticInput(), dir / "report.html");
  EXPECT_EQ(test::ReadText(dir / "report.html"), HtmlReport(SyntheticInput()));
}

}  // namespace
}  // namespace nsl::report
