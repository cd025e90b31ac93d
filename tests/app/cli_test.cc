// End-to-end checks of the nslslam command line: exit codes, one-line errors, JSON output.

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "nslslam/io/image_io.h"
#include "test_util.h"

namespace nsl {
namespace {

struct CmdResult {
  int code = -1;
  std::string out, err;
};

CmdResult Nsl(const std::string& args, const test::TempDir& dir) {
  const std::string out = dir / "stdout.txt", err = dir / "stderr.txt";
  const std::string cmd = std::string(NSL_BINARY) + " " + args + " >" + out + " 2>" + err;
  const int status = std::system(cmd.c_str());
  CmdResult r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  auto slurp = [](const std::string& p) {
    std::ifstream in(p);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

// A failing command: non-zero exit below 128 (no crash), nothing on stdout, a one-line reason.
void ExpectCleanFailure(const CmdResult& r, const std::string& needle) {
  EXPECT_NE(r.code, 0);
  EXPECT_LT(r.code, 128) << "crashed";
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

TEST(Cli, HelpAndVersion) {
  test::TempDir dir;
  for (const char* cmd : {"--help", "eval --help", "eval ate --help", "synth --help",
                          "config dump --help", "demo --help", "info --help", "report --help"}) {
    const CmdResult r = Nsl(cmd, dir);
    EXPECT_EQ(r.code, 0) << cmd;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << cmd;
  }
  EXPECT_NE(Nsl("--version", dir).out.find("nslslam"), std::string::npos);
}

TEST(Cli, UsageErrorsAreOneLine) {
  test::TempDir dir;
  ExpectCleanFailure(Nsl("", dir), "nslslam: error");
  ExpectCleanFailure(Nsl("frobnicate", dir), "nslslam: error");
  ExpectCleanFailure(Nsl("eval ate --gt", dir), "nslslam: error");
  ExpectCleanFailure(Nsl("--set nope.key=1 config dump", dir), "nope.key");
  ExpectCleanFailure(Nsl("--set eval.ate.max_dt=abc config dump", dir), "eval.ate.max_dt");
  ExpectCleanFailure(Nsl("--set eval.ate.align=wobbly config dump", dir), "eval.ate.align");
  ExpectCleanFailure(Nsl("--set mapping.lr.rotation=-1 config dump", dir), "mapping.lr.rotation");
  ExpectCleanFailure(Nsl("--set mapping.feedback_lr.scale=20 config dump", dir),
                     "mapping.feedback_lr.scale");
  ExpectCleanFailure(Nsl("--set tracking.anchor.min_keypoints=5000 config dump", dir),
                     "tracking.anchor.min_keypoints");
  test::WriteText(dir / "bad.yaml", "eval:\n  ate:\n    max_dtt: 1\n");
  ExpectCleanFailure(Nsl("--config " + dir / "bad.yaml" + " config dump", dir), "eval.ate.max_dtt");
}

TEST(Cli, TrainDepthAndNeuralOptionsRefuseBadValuesNamingThem) {
  test::TempDir dir;
  const std::string out = " --out " + dir / "run";
  ExpectCleanFailure(Nsl("train-depth --data " + dir.str() + out + " --stage wobbly", dir),
                     "--stage");
  ExpectCleanFailure(Nsl("train-depth --data " + dir.str() + out + " --prior sideways", dir),
                     "--prior");
  ExpectCleanFailure(Nsl("train-depth --data " + dir.str() + out + " --crop 100x64", dir),
                     "crop_width");
  ExpectCleanFailure(Nsl("train-depth --data " + dir.str() + out, dir),
                     "needs a trained prior (train-depth --stage prior first)");
  ExpectCleanFailure(Nsl("train-depth --prior none --data " + dir / "nope" + out, dir),
                     dir / "nope");
  ExpectCleanFailure(Nsl("train-depth --prior none --data " + dir.str() + out, dir),
                     "neither a sequence (sequence.yaml) nor a folder of sequences");
  EXPECT_FALSE(std::filesystem::exists(dir / "run/checkpoint.pt"));
  ExpectCleanFailure(Nsl("--set depth.neural.scale=2 config dump", dir), "depth.neural.scale");
  ExpectCleanFailure(Nsl("--set depth.neural.min_confidence=1 config dump", dir),
                     "depth.neural.min_confidence");
  ExpectCleanFailure(Nsl("--set depth.neural.edge_step=-1 config dump", dir),
                     "depth.neural.edge_step");
}

TEST(Cli, ConfigDumpShowsOverrides) {
  test::TempDir dir;
  test::WriteText(dir / "c.yaml", "eval:\n  ate:\n    max_dt: 0.05\n");
  const CmdResult r =
      Nsl("--config " + dir / "c.yaml" + " --set threads.num_threads=3 config dump", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("max_dt: 0.05"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("num_threads: 3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("synth:"), std::string::npos);
}

TEST(Cli, EvalAteJsonAndBadTrajectories) {
  test::TempDir dir;
  std::string gt, est;
  for (int i = 0; i < 50; ++i) {
    gt += Str(i * 0.1, " ", 0.1 * i, " 0 0 0 0 0 1\n");
    est += Str(i * 0.1 + 0.001, " ", 0.1 * i + (i % 2 ? 0.01 : -0.01), " 0 0 0 0 0 1\n");
  }
  test::WriteText(dir / "gt.txt", gt);
  test::WriteText(dir / "est.txt", est);
  const CmdResult r =
      Nsl("eval ate --gt " + dir / "gt.txt" + " --est " + dir / "est.txt" + " --align first-frame",
          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["pairs"], 50);
  EXPECT_NEAR(j["rmse"].get<double>(), 0.02 * std::sqrt(25.0 / 50.0), 1e-9);  // 0 or 0.02 off
  test::WriteText(dir / "bad.txt", "0 0 0 0 0 0 0 1\n0.1 0 0 zero 0 0 0 1\n");
  ExpectCleanFailure(Nsl("eval ate --gt " + dir / "bad.txt" + " --est " + dir / "est.txt", dir),
                     "bad.txt:2");
  ExpectCleanFailure(Nsl("eval ate --gt " + dir / "missing.txt" + " --est " + dir / "est.txt", dir),
                     "missing.txt");
  ExpectCleanFailure(
      Nsl("eval ate --align sideways --gt " + dir / "gt.txt" + " --est " + dir / "est.txt", dir),
      "align");
}

TEST(Cli, SynthInfoAndEvalDepthEndToEnd) {
  test::TempDir dir;
  const std::string seq = dir / "seq";
  CmdResult r =
      Nsl("--log-level warn synth --preset room1 --frames 3 --size 64x48 --out " + seq, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["frames"], 3);
  r = Nsl("info --sequence " + seq, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto info = nlohmann::json::parse(r.out);
  EXPECT_EQ(info["format"], "nslslam-sl");
  EXPECT_EQ(info["num_frames"], 3);
  // Ground truth evaluated against itself: perfect scores.
  r = Nsl("eval depth --sequence " + seq + " --depth " + seq + "/depth_gt", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto d = nlohmann::json::parse(r.out);
  EXPECT_DOUBLE_EQ(d["pooled"]["rmse"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(d["pooled"]["valid_fraction"].get<double>(), 1.0);
  // On the support of another method: a mask valid only in the left half of each frame.
  std::filesystem::create_directories(dir / "mask");
  for (int i = 0; i < 3; ++i) {
    DepthImage m(64, 48, 0.0f);
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 32; ++x) m(x, y) = 1.0f;
    char name[16];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    io::WriteDepthPng((std::filesystem::path(dir / "mask") / name).string(), m, 5000.0);
  }
  r = Nsl("eval depth --sequence " + seq + " --depth " + seq + "/depth_gt --common-with " +
              dir / "mask",
          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto c = nlohmann::json::parse(r.out);
  EXPECT_DOUBLE_EQ(c["pooled"]["rmse"].get<double>(), 0.0);
  EXPECT_NEAR(c["pooled"]["valid_fraction"].get<double>(), 0.5, 0.05);
  std::filesystem::remove(dir / "mask/000002.png");
  ExpectCleanFailure(Nsl("eval depth --sequence " + seq + " --depth " + seq +
                             "/depth_gt --common-with " + dir / "mask",
                         dir),
                     "000002.png");
  // Bad input.
  ExpectCleanFailure(Nsl("synth --preset room1 --size 64by48 --out " + dir / "x", dir), "--size");
  ExpectCleanFailure(Nsl("synth --preset attic --out " + dir / "x", dir), "attic");
  ExpectCleanFailure(Nsl("info --sequence " + dir / "nowhere", dir), "nowhere");
  ExpectCleanFailure(Nsl("eval depth --sequence " + seq + " --depth " + dir / "none", dir), "none");
  std::filesystem::resize_file(seq + "/depth_gt/000001.png", 40);
  ExpectCleanFailure(Nsl("eval depth --sequence " + seq + " --depth " + seq + "/depth_gt", dir),
                     "000001.png");
}

// `eval consistency` on a synthetic sequence: the ground truth as the estimate agrees with itself
// and flags nothing; an estimate with a step of 5 cm along each axis flags the pair across the
// step as the estimate's.
TEST(Cli, EvalConsistencyFlagsTheStepOfATrajectory) {
  test::TempDir dir;
  const std::string seq = dir / "seq";
  CmdResult r =
      Nsl("--log-level warn synth --preset room1 --frames 8 --size 160x120 --out " + seq, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  r = Nsl("--log-level warn eval consistency --sequence " + seq + " --est " + seq +
              "/groundtruth.txt --set eval.consistency.baselines='1 3'",
          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["depth"], "depth_gt");
  EXPECT_EQ(j["reference"], "groundtruth");
  ASSERT_EQ(j["baselines"].size(), 2u);
  EXPECT_EQ(j["baselines"][0]["estimate"]["pairs"], 7);
  EXPECT_EQ(j["baselines"][1]["estimate"]["pairs"], 5);
  EXPECT_LT(j["baselines"][0]["estimate"]["median_abs_error"].get<double>(), 0.003);
  EXPECT_TRUE(j["estimate_suspect_pairs"].empty());
  EXPECT_TRUE(j["reference_suspect_pairs"].empty());
  // The same poses, frames 4 on moved 5 cm along each world axis (a slide along a wall alone would
  // not show in depth).
  std::ifstream in(seq + "/groundtruth.txt");
  std::ofstream out(dir / "step.txt");
  int row = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::array<double, 8> v{};
    for (double& x : v) fields >> x;
    if (row++ >= 4)
      for (int k = 1; k <= 3; ++k) v[k] += 0.05;
    out << std::setprecision(17) << v[0];
    for (int k = 1; k < 8; ++k) out << " " << v[k];
    out << "\n";
  }
  out.close();
  r = Nsl("--log-level warn eval consistency --per-pair --sequence " + seq + " --est " +
              dir / "step.txt",
          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["baselines"][0]["pairs"].size(), 7u);
  EXPECT_EQ(j["baselines"][0]["pairs"][3]["frames"], (std::vector<int>{3, 4}));
  EXPECT_GT(j["baselines"][0]["pairs"][3]["estimate"].get<double>(), 0.01);
  ASSERT_EQ(j["estimate_suspect_pairs"].size(), 1u) << r.out;
  EXPECT_EQ(j["estimate_suspect_pairs"][0]["frames"], (std::vector<int>{3, 4}));
  EXPECT_TRUE(j["reference_suspect_pairs"].empty());
  // Bad input.
  ExpectCleanFailure(
      Nsl("eval consistency --sequence " + seq + " --est " + dir / "missing.txt", dir),
      "missing.txt");
  ExpectCleanFailure(Nsl("eval consistency --sequence " + seq + " --est " + dir / "step.txt" +
                             " --set eval.consistency.baselines=0",
                         dir),
                     "baselines");
}

std::vector<std::string> FileNames(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// `depth` into the folder of an earlier decode: no frame of the earlier one stays, whether this
// decode covers fewer frames or fails half way, so `eval depth` counts the frames it lacks.
TEST(Cli, DepthLeavesNoFrameOfAnEarlierDecode) {
  test::TempDir dir;
  const std::string seq = dir / "seq", out = dir / "depth";
  ASSERT_EQ(
      Nsl("--log-level warn synth --preset room1 --frames 6 --size 64x48 --out " + seq, dir).code,
      0);
  // The earlier decode's frames (ground truth, which eval depth would score as perfect), the
  // temporary of a killed decode and a file of the user's.
  const auto plant_earlier_decode = [&] {
    std::filesystem::create_directories(out);
    for (const char* f : {"000000.png", "000003.png", "000005.png"})
      std::filesystem::copy_file(seq + "/depth_gt/" + f, out + "/" + f,
                                 std::filesystem::copy_options::overwrite_existing);
    test::WriteText(out + "/.000004.png.tmp-999", "partial");
    test::WriteText(out + "/notes.txt", "the user's");
  };
  const auto missing_frames = [&] {
    const CmdResult r = Nsl("eval depth --sequence " + seq + " --depth " + out, dir);
    EXPECT_EQ(r.code, 0) << r.err;
    return r.code == 0 ? nlohmann::json::parse(r.out)["missing_frames"].get<int>() : -1;
  };
  plant_earlier_decode();
  CmdResult r =
      Nsl("--threads 2 depth --sequence " + seq + " --decoder sgm --frames 2 --out " + out, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(FileNames(out), (std::vector<std::string>{"000000.png", "000001.png", "notes.txt"}));
  EXPECT_EQ(missing_frames(), 4);

  // A decode that fails at frame 3 (a truncated IR image) leaves frames 0 to 2 of its own.
  plant_earlier_decode();
  std::filesystem::resize_file(seq + "/ir_left/000003.png", 40);
  r = Nsl("--threads 2 --log-level warn depth --sequence " + seq + " --decoder sgm --out " + out,
          dir);
  ExpectCleanFailure(r, "ir_left/000003.png");
  EXPECT_EQ(FileNames(out),
            (std::vector<std::string>{"000000.png", "000001.png", "000002.png", "notes.txt"}));
  EXPECT_EQ(missing_frames(), 3);

  // The sequence's own frame folders are never an output: their frames would be removed.
  for (const char* own : {"/depth_gt", "/ir_left", "/depth_gt/../rgb", ""}) {
    r = Nsl("--log-level warn depth --sequence " + seq + " --decoder sgm --out " + seq + own, dir);
    ExpectCleanFailure(r, "--out");
  }
  EXPECT_TRUE(std::filesystem::exists(seq + "/depth_gt/000005.png"));
  EXPECT_TRUE(std::filesystem::exists(seq + "/rgb/000005.png"));
}

// Two TUM trajectories 0.1 s apart in time over 5 s (gt.txt, est.txt), est shifted by `dt` s.
void WriteTrajectories(const test::TempDir& dir, double dt) {
  std::string gt, est;
  for (int i = 0; i < 50; ++i) {
    gt += Str(i * 0.1, " ", 0.1 * i, " 0 0 0 0 0 1\n");
    est += Str(i * 0.1 + dt, " ", 0.1 * i, " 0.01 0 0 0 0 1\n");
  }
  test::WriteText(dir / "gt.txt", gt);
  test::WriteText(dir / "est.txt", est);
}

// An ASCII point-cloud PLY.
void WritePointPly(const std::string& path, const std::vector<std::array<double, 3>>& points) {
  std::string ply = Str("ply\nformat ascii 1.0\nelement vertex ", points.size(),
                        "\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
  for (const auto& p : points) ply += Str(p[0], " ", p[1], " ", p[2], "\n");
  test::WriteText(path, ply);
}

// A flag's value always overrides the option (no "if positive" fallback to the default), so a
// negative, NaN or infinite value fails like --set's, naming the flag and the field.
TEST(Cli, NumericFlagsRejectNegativeNanAndInfinity) {
  test::TempDir dir;
  WriteTrajectories(dir, 0.001);
  const std::string traj = " --gt " + dir / "gt.txt" + " --est " + dir / "est.txt";
  for (const char* v : {"-1", "0", "nan", "inf", "-inf", "abc"}) {
    SCOPED_TRACE(v);
    const std::string value = std::string("=") + v;  // "--flag=-inf": not read as short flags
    ExpectCleanFailure(Nsl("eval ate" + traj + " --max-dt" + value, dir),
                       "--max-dt: eval.ate.max_dt");
    ExpectCleanFailure(Nsl("eval rpe" + traj + " --delta-unit f --delta" + value, dir),
                       "--delta: eval.rpe.delta");
    ExpectCleanFailure(Nsl("eval recon --gt " + dir / "gt.ply" + " --est " + dir / "gt.ply" +
                               " --threshold" + value,
                           dir),
                       "--threshold: eval.recon.threshold");
    ExpectCleanFailure(
        Nsl("eval depth --sequence " + dir / "seq" + " --depth " + dir / "d" + " --scale" + value,
            dir),
        "--scale");
    ExpectCleanFailure(
        Nsl("synth --preset room1 --frames 2 --size 64x48 --out " + dir / "s" + " --fps" + value,
            dir),
        "--fps: synth.fps");
    if (std::string(v) != "0") {  // 0 is a valid --min-alpha
      ExpectCleanFailure(
          Nsl("render --gaussians " + dir / "g.ply" + " --trajectory " + dir / "gt.txt" +
                  " --camera 64,48,50,50,31.5,23.5 --out " + dir / "r" + " --min-alpha" + value,
              dir),
          "--min-alpha");
    }
    EXPECT_FALSE(test::Exists(dir / "s")) << "synth wrote before failing";
    EXPECT_FALSE(test::Exists(dir / "r")) << "render wrote before failing";
  }
  // The flags' other bounds (a min-alpha of 1 or more is never exceeded).
  for (const char* v : {"1", "1.5"}) {
    ExpectCleanFailure(
        Nsl("render --gaussians " + dir / "g.ply" + " --trajectory " + dir / "gt.txt" +
                " --camera 64,48,50,50,31.5,23.5 --out " + dir / "r" + " --min-alpha " + v,
            dir),
        "--min-alpha");
  }
  // Integer flags: negative counts, and what does not parse as an integer.
  for (const char* v : {"-1", "nan", "inf", "1.5"}) {
    SCOPED_TRACE(v);
    const std::string value = std::string("=") + v;  // "--flag=-inf": not read as short flags
    ExpectCleanFailure(
        Nsl("run --sequence " + dir / "seq" + " --out " + dir / "o" + " --frames" + value, dir),
        "--frames");
    ExpectCleanFailure(
        Nsl("depth --sequence " + dir / "seq" + " --out " + dir / "o" + " --frames" + value, dir),
        "--frames");
    ExpectCleanFailure(
        Nsl("depth --sequence " + dir / "seq" + " --out " + dir / "o" + " --first" + value, dir),
        "--first");
    ExpectCleanFailure(Nsl("--threads" + value + " config dump", dir), "--threads");
    ExpectCleanFailure(
        Nsl("synth --preset room1 --size 64x48 --out " + dir / "s" + " --frames" + value, dir),
        "frames");
    ExpectCleanFailure(Nsl("demo --out " + dir / "demo" + " --frames" + value, dir), "frames");
    ExpectCleanFailure(
        Nsl("synth --preset room1 --size 64x48 --out " + dir / "s" + " --seed" + value, dir),
        "--seed");
    EXPECT_FALSE(test::Exists(dir / "o")) << "wrote before failing";
    EXPECT_FALSE(test::Exists(dir / "demo")) << "demo wrote before failing";
  }
  ExpectCleanFailure(
      Nsl("run --sequence " + dir / "seq" + " --out " + dir / "o" + " --frames -1", dir),
      "--frames: pipeline.max_frames must be >= 0");
  ExpectCleanFailure(Nsl("synth --preset room1 --frames 0 --size 64x48 --out " + dir / "s", dir),
                     "frames must be in [1, 1000000], got 0");
  ExpectCleanFailure(Nsl("demo --out " + dir / "demo" + " --frames -5", dir),
                     "frames must be in [1, 1000000], got -5");
  ExpectCleanFailure(Nsl("synth --preset room1 --size 0x0 --out " + dir / "s", dir),
                     "width x height");
  // The examples of the report, with the messages they give now.
  ExpectCleanFailure(Nsl("eval ate" + traj + " --max-dt -1", dir),
                     "--max-dt: eval.ate.max_dt must be positive, got -1");
  ExpectCleanFailure(Nsl("eval rpe" + traj + " --delta -3 --delta-unit f", dir),
                     "--delta: eval.rpe.delta must be positive, got -3");
  ExpectCleanFailure(
      Nsl("eval recon --gt " + dir / "gt.ply" + " --est " + dir / "gt.ply" + " --threshold nan",
          dir),
      "--threshold: eval.recon.threshold: expected a number, got 'nan'");
  ExpectCleanFailure(
      Nsl("eval depth --sequence " + dir / "seq" + " --depth " + dir / "d" + " --scale -5000", dir),
      "--scale: must be positive, got '-5000'");
  ExpectCleanFailure(Nsl("synth --preset room1 --out " + dir / "s" + " --fps -30", dir),
                     "--fps: synth.fps must be positive, got -30");
  ExpectCleanFailure(
      Nsl("render --gaussians " + dir / "g.ply" + " --trajectory " + dir / "gt.txt" +
              " --camera 64,48,50,50,31.5,23.5 --out " + dir / "r" + " --min-alpha -5",
          dir),
      "--min-alpha: must be in [0, 1), got '-5'");
}

// A given flag overrides --config and --set; a valid one is used as given.
TEST(Cli, ConfigFlagsOverrideTheConfig) {
  test::TempDir dir;
  WriteTrajectories(dir, 0.001);
  const std::string traj = " --gt " + dir / "gt.txt" + " --est " + dir / "est.txt";
  CmdResult r = Nsl("--set eval.ate.max_dt=0.5 eval ate" + traj + " --max-dt 0.005", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(r.out)["max_dt"].get<double>(), 0.005);
  r = Nsl("--set eval.ate.max_dt=0.5 eval ate" + traj, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(r.out)["max_dt"].get<double>(), 0.5);
  r = Nsl("eval rpe" + traj + " --delta 3 --delta-unit f", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(r.out)["delta"].get<double>(), 3.0);
  WritePointPly(dir / "a.ply", {{0, 0, 0}, {1, 0, 0}});
  WritePointPly(dir / "b.ply", {{0, 0, 0}, {1.05, 0, 0}});
  r = Nsl("eval recon --gt " + dir / "a.ply" + " --est " + dir / "b.ply" + " --threshold 0.1", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_DOUBLE_EQ(j["threshold"].get<double>(), 0.1);
  EXPECT_DOUBLE_EQ(j["precision"].get<double>(), 1.0);
  // A bad --set still fails when a flag would override the same field.
  ExpectCleanFailure(Nsl("--set eval.ate.max_dt=-1 eval ate" + traj + " --max-dt 0.01", dir),
                     "eval.ate.max_dt must be positive");
}

// Output that cannot be written is an error, not a success.
TEST(Cli, StdoutWriteErrorsAreErrors) {
  if (!std::filesystem::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  test::TempDir dir;
  const std::string err = dir / "stderr.txt";
  test::WriteText(dir / "t.txt", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n");
  for (const std::string& args : std::vector<std::string>{
           "config dump", "--help", "eval ate --gt " + dir / "t.txt" + " --est " + dir / "t.txt"}) {
    const int status =
        std::system((std::string(NSL_BINARY) + " " + args + " >/dev/full 2>" + err).c_str());
    ASSERT_TRUE(WIFEXITED(status)) << args;
    EXPECT_EQ(WEXITSTATUS(status), 1) << args;
    std::ifstream in(err);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("stdout"), std::string::npos) << args << ": " << text;
  }
}

// With nothing to measure the evaluations fail naming the file, instead of printing perfect
// (zero-error) metrics.
TEST(Cli, EvaluationsOfNothingFailNamingTheFile) {
  test::TempDir dir;
  const std::string seq = dir / "seq";
  CmdResult r =
      Nsl("--log-level warn synth --preset room1 --frames 2 --size 64x48 --out " + seq, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  // Depth: PNGs without a valid pixel.
  std::filesystem::create_directories(dir / "empty");
  std::filesystem::create_directories(dir / "half");
  for (int i = 0; i < 2; ++i) {
    char name[16];
    std::snprintf(name, sizeof(name), "/%06d.png", i);
    io::WriteDepthPng(dir / "empty" + name, DepthImage(64, 48, 0.0f), 5000.0);
    std::filesystem::copy_file(seq + "/depth_gt" + name, dir / "half" + name);
  }
  io::WriteDepthPng(dir / "half/000001.png", DepthImage(64, 48, 0.0f), 5000.0);
  ExpectCleanFailure(Nsl("eval depth --sequence " + seq + " --depth " + dir / "empty", dir),
                     dir / "empty" + ": no valid depth at any of the");
  ExpectCleanFailure(Nsl("eval depth --sequence " + seq + " --depth " + seq +
                             "/depth_gt --common-with " + dir / "empty",
                         dir),
                     "--common-with " + dir / "empty");
  ExpectCleanFailure(Nsl("--set eval.depth.min_depth=1000 eval depth --sequence " + seq +
                             " --depth " + seq + "/depth_gt",
                         dir),
                     seq + ": its depth_gt has no valid pixel");
  // A frame without valid pixels among measured ones: its metrics are null, not 0.
  r = Nsl("eval depth --per-frame --sequence " + seq + " --depth " + dir / "half", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto d = nlohmann::json::parse(r.out);
  ASSERT_EQ(d["per_frame"].size(), 2u);
  EXPECT_DOUBLE_EQ(d["per_frame"][0]["rmse"].get<double>(), 0.0);
  EXPECT_EQ(d["per_frame"][1]["count"], 0);
  for (const char* k : {"rmse", "mae", "median_abs_error", "absrel", "delta_105", "delta_125"})
    EXPECT_TRUE(d["per_frame"][1][k].is_null()) << k;
  EXPECT_DOUBLE_EQ(d["per_frame"][1]["valid_fraction"].get<double>(), 0.0);
  EXPECT_NEAR(d["pooled"]["valid_fraction"].get<double>(), 0.5, 0.05);

  // Reconstruction: an estimate or a ground truth without points.
  WritePointPly(dir / "pts.ply", {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}});
  WritePointPly(dir / "none.ply", {});
  ExpectCleanFailure(Nsl("eval recon --gt " + dir / "pts.ply" + " --est " + dir / "none.ply", dir),
                     dir / "none.ply" + ": the estimate has no points");
  ExpectCleanFailure(Nsl("eval recon --gt " + dir / "none.ply" + " --est " + dir / "pts.ply", dir),
                     dir / "none.ply" + ": the ground truth has no points");
  r = Nsl("eval recon --gt " + dir / "pts.ply" + " --est " + dir / "pts.ply", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(r.out)["fscore"].get<double>(), 1.0);

  // Trajectories without associated poses (the estimate 100 s later).
  WriteTrajectories(dir, 100.0);
  const std::string traj = " --gt " + dir / "gt.txt" + " --est " + dir / "est.txt";
  ExpectCleanFailure(Nsl("eval ate" + traj, dir), dir / "est.txt vs " + dir / "gt.txt");
  ExpectCleanFailure(Nsl("eval rpe" + traj, dir), dir / "est.txt vs " + dir / "gt.txt");
  ExpectCleanFailure(
      Nsl("eval gap --reference " + dir / "gt.txt" + " --est " + dir / "est.txt", dir),
      dir / "est.txt vs " + dir / "gt.txt");
}

// A RealSense-layout folder (ir_left/, ir_right/, depth/) of a fronto-parallel random-dot plane
// at a constant 10 px disparity: fx * B = 64 * 0.05 = 3.2 px m, so z = 0.32 m; its calibration
// lives outside the folder.
std::string WriteRealSenseFolder(const test::TempDir& dir, std::string* calibration) {
  const std::string root = dir / "rs";
  for (const char* d : {"ir_left", "ir_right", "depth"})
    std::filesystem::create_directories(root + "/" + d);
  constexpr int kW = 128, kH = 64, kDisparity = 10;
  uint32_t state = 12345;
  auto next = [&] {
    state = state * 1664525u + 1013904223u;
    return static_cast<uint8_t>(state >> 24);
  };
  for (int i = 0; i < 2; ++i) {
    ImageU8 right(kW, kH), left(kW, kH);
    for (uint8_t& v : right.pixels()) v = next();
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) left(x, y) = x >= kDisparity ? right(x - kDisparity, y) : next();
    char name[16];
    std::snprintf(name, sizeof(name), "/%06d.png", i);
    io::WriteGray8(root + "/ir_left" + name, left);
    io::WriteGray8(root + "/ir_right" + name, right);
    // The camera's depth: 320 mm, none in the first 30 columns.
    ImageU16 camera(kW, kH, 320);
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < 30; ++x) camera(x, y) = 0;
    io::WriteGray16(root + "/depth" + name, camera);
  }
  *calibration = dir / "rs_calibration.yaml";
  test::WriteText(*calibration,
                  "ir: {width: 128, height: 64, fx: 64, fy: 64, cx: 63.5, cy: 31.5}\n"
                  "baseline: 0.05\n");
  return root;
}

TEST(Cli, DepthOnARealSenseFolder) {
  test::TempDir dir;
  std::string calibration;
  const std::string root = WriteRealSenseFolder(dir, &calibration);
  const std::string out = dir / "decoded";
  CmdResult r = Nsl("--log-level warn depth --sequence " + root +
                        " --set sequence.calibration=" + calibration + " --out " + out,
                    dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["frames"], 2);
  EXPECT_DOUBLE_EQ(j["depth_scale"].get<double>(), 1000.0);
  EXPECT_GT(j["valid_fraction"].get<double>(), 0.6);
  const DepthImage z = io::ReadDepthPng(out + "/000001.png", 1000.0, {128, 64});
  int near = 0, valid = 0;
  for (int y = 8; y < 56; ++y)
    for (int x = 30; x < 120; ++x) {
      if (!(z(x, y) > 0)) continue;
      ++valid;
      near += std::abs(z(x, y) - 0.32f) < 0.0015f;
    }
  EXPECT_GT(valid, 48 * 90 * 9 / 10);
  EXPECT_GT(near, valid * 95 / 100);
  // Against the camera's depth (no depth_gt): valid_fraction over the pixels where the camera has
  // depth, and the median |dz|.
  r = Nsl("--log-level error eval depth --sequence " + root +
              " --set sequence.calibration=" + calibration + " --depth " + out,
          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto e = nlohmann::json::parse(r.out);
  EXPECT_EQ(e["reference"], "sensor_depth");
  EXPECT_EQ(e["pooled"]["gt_count"], 2 * (128 - 30) * 64);
  EXPECT_GT(e["pooled"]["valid_fraction"].get<double>(), 0.8);
  EXPECT_LE(e["pooled"]["median_abs_error"].get<double>(), 0.0005);  // within a millimetre step
  // Without the calibration the reader says how to give it.
  ExpectCleanFailure(Nsl("depth --sequence " + root + " --out " + out, dir),
                     "sequence.calibration");
}

}  // namespace
}  // namespace nsl

namespace nsl {
namespace {

TEST(Cli, RenderAGaussianPlyAlongATrajectory) {
  test::TempDir dir;
  // Two Gaussians 2 m in front of the camera, in the 3DGS layout (ASCII PLY).
  std::string ply = "ply\nformat ascii 1.0\nelement vertex 2\n";
  for (const char* p : {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                        "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"}) {
    ply += std::string("property float ") + p + "\n";
  }
  ply += "end_header\n";
  ply += "0 0 2 0 0 0 1.7 -1.7 -1.7 5 -2.5 -2.5 -2.5 1 0 0 0\n";
  ply += "0.3 0 2.5 0 0 0 -1.7 1.7 -1.7 5 -2.5 -2.5 -2.5 1 0 0 0\n";
  test::WriteText(dir / "g.ply", ply);
  test::WriteText(dir / "t.txt", "0 0 0 0 0 0 0 1\n1 0.05 0 0 0 0 0 1\n");
  CmdResult r = Nsl("render --gaussians " + dir / "g.ply" + " --trajectory " + dir / "t.txt" +
                        " --camera 64,48,50,50,31.5,23.5 --out " + dir / "r",
                    dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["frames"], 2);
  EXPECT_TRUE(std::filesystem::exists(dir / "r/color/000001.png"));
  EXPECT_TRUE(std::filesystem::exists(dir / "r/depth/000000.png"));
  // Frame 0 looks straight at the first Gaussian: every depth kind reports ~2 m at its centre.
  for (const char* kind : {"surface", "median", "mean"}) {
    const std::string o = dir / (std::string("k_") + kind);
    r = Nsl("render --gaussians " + dir / "g.ply" + " --trajectory " + dir / "t.txt" +
                " --camera 64,48,50,50,31.5,23.5 --depth-kind " + kind + " --out " + o,
            dir);
    ASSERT_EQ(r.code, 0) << kind << ": " << r.err;
    const DepthImage d = io::ReadDepthPng(o + "/depth/000000.png", 5000.0);
    EXPECT_NEAR(d(31, 23), 2.0f, 0.01f) << kind;
  }
  ExpectCleanFailure(Nsl("render --gaussians " + dir / "g.ply" + " --trajectory " + dir / "t.txt" +
                             " --camera 64x48 --out " + dir / "r",
                         dir),
                     "--camera");
  test::WriteText(dir / "bad.ply",
                  "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n");
  ExpectCleanFailure(Nsl("render --gaussians " + dir / "bad.ply" + " --trajectory " +
                             dir / "t.txt" + " --camera 64,48,50,50,31.5,23.5 --out " + dir / "r",
                         dir),
                     "bad.ply");
}

}  // namespace
}  // namespace nsl
