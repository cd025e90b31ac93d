// End-to-end checks of `nslslam run` on a tiny synthetic sequence.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "test_util.h"

namespace nsl {
namespace {

int TrajectoryRows(const std::string& path) {
  int rows = 0;
  std::ifstream traj(path);
  for (std::string line; std::getline(traj, line);)
    if (!line.empty() && line[0] != '#') ++rows;
  return rows;
}

// The files of `dir` whose names start with a dot: AtomicFile's temporaries, which a run that
// ended (finished, failed or interrupted) must not leave behind.
std::vector<std::string> HiddenFiles(const std::string& dir) {
  std::vector<std::string> hidden;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string()[0] == '.') hidden.push_back(e.path().filename().string());
  return hidden;
}

class RunCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    ASSERT_EQ(
        test::RunNslslam(
            "--threads 2 synth --preset room1 --frames 20 --size 212x120 --out " + (*dir_ / "seq"),
            *dir_ / "synth.log"),
        0)
        << test::ReadText(*dir_ / "synth.log");
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static test::TempDir* dir_;
};
test::TempDir* RunCli::dir_ = nullptr;

TEST_F(RunCli, DepthGtWritesEveryFileWithSaneAte) {
  const std::string out = *dir_ / "run";
  ASSERT_EQ(
      test::RunNslslam("--threads 2 run --sequence " + (*dir_ / "seq") + " --depth gt --out " + out,
                       *dir_ / "run.log"),
      0)
      << test::ReadText(*dir_ / "run.log");
  for (const char* f : {"trajectory.txt", "reconstruction.ply", "gaussians.ply", "timings.json",
                        "metrics.json", "tracking_frames.json", "report.html"})
    EXPECT_TRUE(test::Exists(out + "/" + f)) << f;
  int rows = 0;
  std::ifstream traj(out + "/trajectory.txt");
  for (std::string line; std::getline(traj, line);)
    if (!line.empty() && line[0] != '#') ++rows;
  EXPECT_EQ(rows, 20);
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  EXPECT_TRUE(m["complete"].get<bool>());
  EXPECT_FALSE(m.contains("stopped"));
  EXPECT_TRUE(HiddenFiles(out).empty());
  EXPECT_LT(m["ate_first_frame_rmse"].get<double>(), 0.02);
  EXPECT_LT(m["ate"]["se3"]["rmse"].get<double>(), 0.02);
  EXPECT_EQ(m["tracking"]["lost_frames"].get<int>(), 0);
  EXPECT_EQ(m["tracking"]["status"].size(), 20u);
  EXPECT_GT(m["reconstruction"]["precision"].get<double>(), 0.9);
  EXPECT_TRUE(m["reconstruction"]["accuracy_mean"].is_number());
  const auto t = nlohmann::json::parse(test::ReadText(out + "/timings.json"));
  for (const char* k : {"load_s", "depth_s", "tracking_s", "map_s", "reconstruction_s", "total_s"})
    EXPECT_TRUE(t.contains(k)) << k;
  const std::string header = test::ReadText(out + "/gaussians.ply").substr(0, 2000);
  for (const char* p : {"property float x\n", "property float f_dc_0\n", "property float opacity\n",
                        "property float scale_2\n", "property float rot_3\n"})
    EXPECT_NE(header.find(p), std::string::npos) << p;
}

TEST_F(RunCli, AnchorsOffAndFrameLimitViaConfig) {
  const std::string out = *dir_ / "run_noanc";
  ASSERT_EQ(test::RunNslslam("--threads 2 run --sequence " + (*dir_ / "seq") + " --out " + out +
                                 " --frames 8 --set tracking.anchors=false",
                             *dir_ / "noanc.log"),
            0)
      << test::ReadText(*dir_ / "noanc.log");
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  EXPECT_EQ(m["frames"].get<int>(), 8);
  EXPECT_FALSE(m["tracking"]["anchors"].get<bool>());
  EXPECT_EQ(m["tracking"]["mean_anchor_count"].get<double>(), 0.0);
}

// With one thread the whole run (the backend's solves, the optimised map's mapper) happens in
// the caller's thread: two runs write the same bytes, but for the timings (timings.json, each
// frame's "ms" in tracking_frames.json, and report.html, which shows them).
TEST_F(RunCli, OneThreadGivesByteIdenticalOutputs) {
  for (const std::string extra : {"", " --set mapping.enabled=true"}) {
    std::vector<std::string> outs;
    for (int k = 0; k < 2; ++k) {
      outs.push_back(*dir_ / ("run_det" + std::to_string(k)));
      ASSERT_EQ(test::RunNslslam("--threads 1 run --sequence " + (*dir_ / "seq") + " --out " +
                                     outs.back() + " --depth sgm --frames 12" + extra,
                                 *dir_ / "det.log"),
                0)
          << test::ReadText(*dir_ / "det.log");
    }
    int compared = 0;
    for (const auto& e : std::filesystem::directory_iterator(outs[0])) {
      const std::string name = e.path().filename().string();
      if (name == "timings.json" || name == "report.html") continue;
      std::string a = test::ReadText(outs[0] + "/" + name),
                  b = test::ReadText(outs[1] + "/" + name);
      if (name == "tracking_frames.json") {
        auto ja = nlohmann::json::parse(a), jb = nlohmann::json::parse(b);
        for (auto* j : {&ja, &jb})
          for (auto& f : *j) f.erase("ms");
        a = ja.dump();
        b = jb.dump();
      }
      EXPECT_FALSE(a.empty()) << name;
      EXPECT_TRUE(a == b) << name << " differs between two one-thread runs" << extra;
      ++compared;
    }
    EXPECT_GE(compared, 5) << extra;  // trajectory, metrics, frames, reconstruction, Gaussians
  }
}

// export colmap: the run's poses and reconstruction as a COLMAP text model, one image per frame.
TEST_F(RunCli, ExportColmapWritesTheRunAsATextModel) {
  const std::string out = *dir_ / "run_colmap";
  ASSERT_EQ(test::RunNslslam(
                "--threads 2 run --sequence " + (*dir_ / "seq") + " --out " + out + " --frames 6",
                *dir_ / "colmap_run.log"),
            0)
      << test::ReadText(*dir_ / "colmap_run.log");
  const std::string model = *dir_ / "colmap";
  ASSERT_EQ(
      test::RunNslslam("export colmap --run " + out + " --out " + model, *dir_ / "colmap.json"), 0)
      << test::ReadText(*dir_ / "colmap.json");
  const auto j = nlohmann::json::parse(test::ReadText(*dir_ / "colmap.json"));
  EXPECT_EQ(j["images"].get<int>(), 6);
  EXPECT_EQ(j["frames_without_pose"].get<int>(), 14);  // the sequence has 20 frames
  EXPECT_GT(j["points"].get<int>(), 100);
  const std::string images = test::ReadText(model + "/images.txt");
  EXPECT_NE(images.find(" 1 000005.png\n"), std::string::npos) << images;
  EXPECT_NE(test::ReadText(model + "/cameras.txt").find("1 PINHOLE 212 120 "), std::string::npos);
  // A folder that is not a run names what is missing.
  EXPECT_NE(test::RunNslslam("export colmap --run " + (*dir_ / "seq") + " --out " + model,
                             *dir_ / "bad.log"),
            0);
  EXPECT_NE(test::ReadText(*dir_ / "bad.log").find("metrics.json"), std::string::npos)
      << test::ReadText(*dir_ / "bad.log");
}

// batch: two shards run their halves of a manifest into one folder each; --summarize gathers
// them, and a sequence that fails is a row with its error and a non-zero exit, not a stop.
TEST_F(RunCli, BatchShardsAManifestAndSummarizesItsFolders) {
  const std::string manifest = *dir_ / "manifest.txt";
  {
    std::ofstream m(manifest);
    m << "# name per line\n"
      << "seq --name a --set pipeline.max_frames=4\n"
      << "seq --name b --depth sgm --set pipeline.max_frames=4  # decoded depth\n"
      << "missing_sequence --name c\n";
  }
  const std::string out = *dir_ / "batch";
  EXPECT_EQ(
      test::RunNslslam("batch " + manifest + " --out " + out + " --shard 0/2", *dir_ / "b0.json"),
      1)
      << test::ReadText(*dir_ / "b0.json");  // entries 0 and 2: c fails
  EXPECT_EQ(
      test::RunNslslam("batch " + manifest + " --out " + out + " --shard 1/2", *dir_ / "b1.json"),
      0)
      << test::ReadText(*dir_ / "b1.json");
  const auto s0 = nlohmann::json::parse(test::ReadText(out + "/summary_shard_0_of_2.json"));
  ASSERT_EQ(s0["rows"].size(), 2u);
  EXPECT_EQ(s0["rows"][0]["name"], "a");
  EXPECT_EQ(s0["rows"][1]["status"], "error");
  EXPECT_NE(s0["rows"][1]["error"].get<std::string>().find("missing_sequence"), std::string::npos);
  ASSERT_EQ(
      test::RunNslslam("batch " + manifest + " --out " + out + " --summarize", *dir_ / "bs.json"),
      1);
  const auto all = nlohmann::json::parse(test::ReadText(out + "/summary.json"));
  ASSERT_EQ(all["rows"].size(), 3u);
  for (int k : {0, 1}) {
    EXPECT_EQ(all["rows"][k]["status"], "complete") << k;
    EXPECT_EQ(all["rows"][k]["frames"], 4) << k;
    EXPECT_LT(all["rows"][k]["ate_se3_rmse"].get<double>(), 0.05) << k;
  }
  EXPECT_EQ(all["rows"][2]["status"], "missing");
  EXPECT_NE(test::ReadText(out + "/summary.md").find("| b | complete | 4 |"), std::string::npos);
  // Bad manifests and shards name the line or the flag.
  {
    std::ofstream m(manifest);
    m << "seq --name a\nseq --name a\n";
  }
  EXPECT_NE(test::RunNslslam("batch " + manifest + " --out " + out, *dir_ / "bad.log"), 0);
  EXPECT_NE(test::ReadText(*dir_ / "bad.log").find("manifest.txt:2"), std::string::npos)
      << test::ReadText(*dir_ / "bad.log");
  EXPECT_NE(
      test::RunNslslam("batch " + manifest + " --out " + out + " --shard 2/2", *dir_ / "bad.log"),
      0);
  EXPECT_NE(test::ReadText(*dir_ / "bad.log").find("--shard"), std::string::npos);
}

TEST_F(RunCli, TheTsdfMeshIsWrittenOnRequestAndItsOptionsAreChecked) {
  const std::string out = *dir_ / "run_mesh";
  ASSERT_EQ(test::RunNslslam(
                "--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") + " --out " + out +
                    " --frames 8 --set recon.mesh=true --set recon.mesh_voxel_size=0.03",
                *dir_ / "mesh.log"),
            0)
      << test::ReadText(*dir_ / "mesh.log");
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  EXPECT_GT(m["reconstruction_mesh"]["faces"].get<int>(), 1000);
  const std::string header = test::ReadText(out + "/reconstruction_mesh.ply").substr(0, 1000);
  EXPECT_NE(header.find("element face"), std::string::npos) << header;
  const std::string log = *dir_ / "mesh_bad.log";
  EXPECT_EQ(
      test::RunNslslam("run --sequence " + (*dir_ / "seq") + " --out " + (*dir_ / "mesh_bad") +
                           " --set recon.mesh=true --set recon.mesh_truncation=0.001",
                       log),
      1);
  EXPECT_NE(test::ReadText(log).find("recon.mesh_truncation"), std::string::npos)
      << test::ReadText(log);
}

// A run whose reconstruction is empty (all depth outside recon's range) succeeds, but its
// metrics.json does not report the distances of nothing as perfect: they are null.
TEST_F(RunCli, AnEmptyReconstructionIsNotMeasured) {
  const std::string out = *dir_ / "run_empty";
  const std::string log = *dir_ / "empty.log";
  ASSERT_EQ(test::RunNslslam("--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") +
                                 " --out " + out +
                                 " --frames 4 --set recon.min_depth=50 --set recon.max_depth=60",
                             log),
            0)
      << test::ReadText(log);
  EXPECT_NE(test::ReadText(log).find("reconstruction is empty"), std::string::npos)
      << test::ReadText(log);
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  for (const char* scope : {"reconstruction", "reconstruction_observed"}) {
    if (!m.contains(scope)) continue;
    const auto& r = m[scope];
    EXPECT_EQ(r["est_points"], 0) << scope;
    EXPECT_TRUE(r["accuracy_mean"].is_null()) << scope;
    EXPECT_TRUE(r["completion_mean"].is_null()) << scope;
    EXPECT_DOUBLE_EQ(r["precision"].get<double>(), 0.0) << scope;
    EXPECT_DOUBLE_EQ(r["fscore"].get<double>(), 0.0) << scope;
  }
  EXPECT_TRUE(m.contains("reconstruction"));
}

// Ground truth that none of the run's poses associate with (the estimate's stamps shifted by
// eval.ate.offset): the run succeeds and metrics.json says the ATE was not measured.
TEST_F(RunCli, GroundTruthWithoutAssociatedPosesGivesNoAte) {
  const std::string out = *dir_ / "run_unmatched";
  const std::string log = *dir_ / "unmatched.log";
  ASSERT_EQ(test::RunNslslam("--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") +
                                 " --out " + out + " --frames 4 --set eval.ate.offset=100",
                             log),
            0)
      << test::ReadText(log);
  EXPECT_NE(test::ReadText(log).find("no ATE"), std::string::npos) << test::ReadText(log);
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  ASSERT_TRUE(m.contains("ate"));
  EXPECT_TRUE(m["ate"].is_null());
  EXPECT_FALSE(m.contains("ate_first_frame_rmse"));
  EXPECT_FALSE(m.contains("rpe"));
}

// A rerun into the folder of an earlier run leaves none of the earlier run's files (here the mesh
// that only the earlier run wrote, and the temporary of a killed one), and none of the user's
// files goes.
TEST_F(RunCli, ARerunLeavesNoFileOfTheEarlierRun) {
  const std::string out = *dir_ / "rerun";
  ASSERT_EQ(test::RunNslslam("--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") +
                                 " --out " + out + " --frames 6 --set recon.mesh=true",
                             *dir_ / "first.log"),
            0)
      << test::ReadText(*dir_ / "first.log");
  ASSERT_TRUE(test::Exists(out + "/reconstruction_mesh.ply"));
  test::WriteText(out + "/.gaussians.ply.tmp-12345", "remains of a killed run");
  test::WriteText(out + "/notes.txt", "the user's");
  ASSERT_EQ(test::RunNslslam(
                "--threads 2 run --sequence " + (*dir_ / "seq") + " --out " + out + " --frames 4",
                *dir_ / "second.log"),
            0)
      << test::ReadText(*dir_ / "second.log");
  EXPECT_FALSE(test::Exists(out + "/reconstruction_mesh.ply"));
  EXPECT_TRUE(HiddenFiles(out).empty());
  EXPECT_EQ(test::ReadText(out + "/notes.txt"), "the user's");
  EXPECT_EQ(TrajectoryRows(out + "/trajectory.txt"), 4);
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  EXPECT_TRUE(m["complete"].get<bool>());
  EXPECT_EQ(m["frames"].get<int>(), 4);
  EXPECT_FALSE(m.contains("reconstruction_mesh"));
  EXPECT_NE(test::ReadText(*dir_ / "second.log").find("removed 9 files of an earlier run"),
            std::string::npos)
      << test::ReadText(*dir_ / "second.log");
}

// A write that fails half way (here: the file-size limit, as a full disk would) fails the run
// naming the file; no truncated file stays under its name, the earlier run's files are gone,
// and metrics.json says that the run did not complete, and why.
TEST_F(RunCli, AFailedWriteLeavesNoTruncatedFileAndMarksTheRun) {
  const std::string out = *dir_ / "full";
  ASSERT_EQ(test::RunNslslam(
                "--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") + " --out " + out,
                *dir_ / "full_first.log"),
            0);
  test::WriteText(out + "/notes.txt", "the user's");
  // Ignored, SIGXFSZ no longer ends the process: the write beyond 64 KiB fails instead.
  const std::string cmd = "bash -c \"trap '' XFSZ; ulimit -f 64; exec " + std::string(NSL_BINARY) +
                          " --threads 2 run --sequence " + (*dir_ / "seq") + " --out " + out +
                          " --frames 8\" >" + (*dir_ / "full.log") + " 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1) << test::ReadText(*dir_ / "full.log");
  const std::string log = test::ReadText(*dir_ / "full.log");
  EXPECT_NE(log.find("reconstruction.ply: write failed"), std::string::npos) << log;
  EXPECT_EQ(TrajectoryRows(out + "/trajectory.txt"), 8);  // written before the failure: new
  for (const char* f : {"reconstruction.ply", "gaussians.ply", "tracking_frames.json",
                        "timings.json", "report.html"})
    EXPECT_FALSE(test::Exists(out + "/" + f)) << f;
  EXPECT_TRUE(HiddenFiles(out).empty());
  EXPECT_EQ(test::ReadText(out + "/notes.txt"), "the user's");
  const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
  EXPECT_FALSE(m["complete"].get<bool>());
  EXPECT_EQ(m["stopped"], "error");
  EXPECT_NE(m["error"].get<std::string>().find("reconstruction.ply"), std::string::npos);
}

// SIGINT and SIGTERM during a run stop it at the next frame: the outputs hold the frames so far,
// metrics.json says the run is partial, and the exit status is 128 + the signal.
TEST(RunSignals, AnInterruptedRunWritesItsFramesSoFarAndSaysSo) {
  test::TempDir dir;
  constexpr int kFrames = 200;
  ASSERT_EQ(test::RunNslslam("--threads 2 synth --preset room1 --frames " +
                                 std::to_string(kFrames) + " --size 160x96 --out " + (dir / "seq"),
                             dir / "synth.log"),
            0)
      << test::ReadText(dir / "synth.log");
  for (const int signal : {SIGINT, SIGTERM}) {
    const std::string out = dir / ("run" + std::to_string(signal)), log = out + ".log";
    // Fewer mesh samples: the evaluation of the frames so far is part of what is checked, not
    // its precision.
    const std::vector<std::string> args = {
        NSL_BINARY, "--threads",  "2",         "--set",   "eval.recon.mesh_samples=20000",
        "run",      "--sequence", dir / "seq", "--depth", "gt",
        "--out",    out};
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      // The test runner may ignore these; the run must see them as a user's terminal sends them.
      std::signal(SIGINT, SIG_DFL);
      std::signal(SIGTERM, SIG_DFL);
      execv(NSL_BINARY, argv.data());
      _exit(127);
    }
    // The first progress line (a tenth of the frames): well before the last frame.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    const std::string progress = "run: " + std::to_string(kFrames / 10) + "/";
    while (test::ReadText(log).find(progress) == std::string::npos &&
           std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    kill(pid, signal);
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFEXITED(status)) << test::ReadText(log);
    EXPECT_EQ(WEXITSTATUS(status), 128 + signal) << test::ReadText(log);
    const int rows = TrajectoryRows(out + "/trajectory.txt");
    EXPECT_GE(rows, kFrames / 10);
    EXPECT_LT(rows, kFrames) << "the run ended before the signal arrived";
    const auto m = nlohmann::json::parse(test::ReadText(out + "/metrics.json"));
    EXPECT_FALSE(m["complete"].get<bool>());
    EXPECT_EQ(m["stopped"], "interrupted");
    EXPECT_EQ(m["frames"].get<int>(), rows);
    EXPECT_TRUE(m.contains("ate_first_frame_rmse"));  // the frames so far are evaluated
    for (const char* f : {"reconstruction.ply", "gaussians.ply", "timings.json", "report.html"})
      EXPECT_TRUE(test::Exists(out + "/" + f)) << f;
    EXPECT_NE(test::ReadText(out + "/report.html").find("incomplete: interrupted"),
              std::string::npos);
    EXPECT_TRUE(HiddenFiles(out).empty());
  }
}

int Count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t p = text.find(needle); p != std::string::npos; p = text.find(needle, p + 1)) ++n;
  return n;
}

// report.html: written by run (with the frames' IR, SGM depth and error against ground truth),
// written again by `nslslam report` from the folder, skipped with report.enabled=false (and then
// the earlier run's page is gone too).
TEST_F(RunCli, RunWritesReportHtmlAndReportRewritesIt) {
  const std::string out = *dir_ / "run_report";
  ASSERT_EQ(test::RunNslslam("--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") +
                                 " --depth sgm --out " + out + " --frames 10",
                             *dir_ / "report_run.log"),
            0)
      << test::ReadText(*dir_ / "report_run.log");
  const std::string html = test::ReadText(out + "/report.html");
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_EQ(Count(html, "<img src=\"data:image/png;base64,"), 9);  // 3 frames: IR, depth, error
  EXPECT_GE(Count(html, "<svg class=\"plot"), 5);
  EXPECT_NE(html.find("frame 9<br>"), std::string::npos);  // the last frame of this run
  EXPECT_NE(html.find("data-label=\"ground truth\""), std::string::npos);
  const auto t = nlohmann::json::parse(test::ReadText(out + "/timings.json"));
  EXPECT_LT(t["report_s"].get<double>(), 5.0);

  const std::string again = *dir_ / "again.html";
  ASSERT_EQ(test::RunNslslam("--threads 2 report --run " + out + " --out " + again,
                             *dir_ / "report.json"),
            0)
      << test::ReadText(*dir_ / "report.json");
  const auto j = nlohmann::json::parse(test::ReadText(*dir_ / "report.json"));
  EXPECT_EQ(j["out"], again);
  const std::string html2 = test::ReadText(again);
  EXPECT_EQ(static_cast<size_t>(j["bytes"].get<long long>()), html2.size());
  EXPECT_EQ(Count(html2, "<img src=\"data:image/png;base64,"), 9);
  // The default --out is the run's own report.html.
  std::filesystem::remove(out + "/report.html");
  ASSERT_EQ(test::RunNslslam("report --run " + out, *dir_ / "report2.json"), 0)
      << test::ReadText(*dir_ / "report2.json");
  EXPECT_TRUE(test::Exists(out + "/report.html"));

  ASSERT_EQ(test::RunNslslam("--threads 2 --log-level warn run --sequence " + (*dir_ / "seq") +
                                 " --out " + out + " --frames 4 --set report.enabled=false",
                             *dir_ / "noreport.log"),
            0)
      << test::ReadText(*dir_ / "noreport.log");
  EXPECT_FALSE(test::Exists(out + "/report.html"));
  EXPECT_FALSE(nlohmann::json::parse(test::ReadText(out + "/timings.json")).contains("report_s"));
}

// report on folders it cannot report: not a run, a run that did not finish (one-line errors);
// a run whose sequence has gone is reported without ground truth and frames, with a warning.
TEST_F(RunCli, ReportNamesWhatIsMissing) {
  const std::string log = *dir_ / "report_bad.log";
  EXPECT_EQ(test::RunNslslam("report --run " + (*dir_ / "seq"), log), 1);
  EXPECT_NE(test::ReadText(log).find("metrics.json: missing"), std::string::npos)
      << test::ReadText(log);
  const std::string unfinished = *dir_ / "unfinished";
  std::filesystem::create_directories(unfinished);
  test::WriteText(unfinished + "/metrics.json",
                  R"({"complete": false, "stopped": "running", "sequence": "x"})");
  EXPECT_EQ(test::RunNslslam("report --run " + unfinished, log), 1);
  const std::string err = test::ReadText(log);
  EXPECT_NE(err.find("did not finish (stopped: running)"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;

  // A copy of the sequence, run, then moved away.
  const std::string seq = *dir_ / "seq_moved", out = *dir_ / "run_moved";
  std::filesystem::copy(*dir_ / "seq", seq, std::filesystem::copy_options::recursive);
  ASSERT_EQ(test::RunNslslam("--threads 2 --log-level warn run --sequence " + seq + " --out " +
                                 out + " --frames 4",
                             log),
            0)
      << test::ReadText(log);
  std::filesystem::rename(seq, seq + "_gone");
  ASSERT_EQ(test::RunNslslam("report --run " + out + " --out " + (*dir_ / "moved.html"), log), 0)
      << test::ReadText(log);
  EXPECT_NE(test::ReadText(log).find("was not found"), std::string::npos) << test::ReadText(log);
  const std::string html = test::ReadText(*dir_ / "moved.html");
  EXPECT_NE(html.find("sequence was not found"), std::string::npos);
  EXPECT_EQ(Count(html, "<img src=\"data:image/png;base64,"), 0);
}

TEST_F(RunCli, SgmDepthRunsAndBadInputFailsWithOneLine) {
  const std::string log = *dir_ / "sgm.log";
  EXPECT_EQ(test::RunNslslam("--log-level warn run --sequence " + (*dir_ / "seq") +
                                 " --depth sgm --out " + (*dir_ / "sgm"),
                             log),
            0)
      << test::ReadText(log);
  EXPECT_TRUE(std::filesystem::exists(*dir_ / "sgm/trajectory.txt"));
  EXPECT_EQ(
      test::RunNslslam("run --sequence " + (*dir_ / "seq") + " --depth neural --out " +
                           (*dir_ / "x") + " --set depth.neural.weights=" + (*dir_ / "missing.pt"),
                       log),
      1);
  const std::string err = test::ReadText(log);
  EXPECT_NE(err.find("depth.neural: " + (*dir_ / "missing.pt") + ": no such weights file"),
            std::string::npos)
      << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  EXPECT_EQ(test::RunNslslam("run --sequence " + (*dir_ / "nope") + " --out " + (*dir_ / "y"), log),
            1);
  EXPECT_EQ(test::RunNslslam("run --sequence " + (*dir_ / "seq") + " --out " + (*dir_ / "z") +
                                 " --set tracking.gicp.fine_gate=-1",
                             log),
            1);
  EXPECT_NE(test::ReadText(log).find("tracking.gicp"), std::string::npos) << test::ReadText(log);
  EXPECT_EQ(test::RunNslslam("run --help", log), 0);
}

}  // namespace
}  // namespace nsl
