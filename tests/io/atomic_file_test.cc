#include "nslslam/io/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <set>
#include <string>

#include "nslslam/core/error.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/pfm.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/trajectory_io.h"
#include "test_util.h"

namespace nsl::io {
namespace {

namespace fs = std::filesystem;

std::set<std::string> Names(const std::string& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

// Runs `write` with writes beyond `bytes` of a file failing (EFBIG, as a full disk fails them
// with ENOSPC) and returns the message of the nsl::Error it threw ("" if none). Nothing else
// may write files meanwhile, so the test's own output waits until the limit is lifted.
std::string FailingBeyond(rlim_t bytes, const std::function<void()>& write) {
  rlimit saved{};
  EXPECT_EQ(getrlimit(RLIMIT_FSIZE, &saved), 0);
  // Ignored, SIGXFSZ no longer ends the process and write() reports the error instead.
  const auto previous = std::signal(SIGXFSZ, SIG_IGN);
  rlimit limit = saved;
  limit.rlim_cur = bytes;
  EXPECT_EQ(setrlimit(RLIMIT_FSIZE, &limit), 0);
  std::string message;
  try {
    write();
  } catch (const Error& e) {
    message = e.what();
  }
  setrlimit(RLIMIT_FSIZE, &saved);
  std::signal(SIGXFSZ, previous);
  return message;
}

TEST(AtomicFile, CommitReplacesTheFileAndOnlyThen) {
  test::TempDir dir;
  const std::string path = dir / "out.txt";
  test::WriteText(path, "old");
  {
    AtomicFile f(path);
    f.Write("new contents");
    EXPECT_EQ(test::ReadText(path), "old");  // until Commit, readers see the old file
    EXPECT_TRUE(test::Exists(TemporaryPathFor(path)));
    f.Commit();
  }
  EXPECT_EQ(test::ReadText(path), "new contents");
  EXPECT_EQ(Names(dir.str()), std::set<std::string>{"out.txt"});
}

TEST(AtomicFile, WithoutCommitTheFinalNameIsUntouched) {
  test::TempDir dir;
  const std::string old_path = dir / "old.txt", new_path = dir / "new.txt";
  test::WriteText(old_path, "old");
  try {
    AtomicFile a(old_path), b(new_path);
    a.Write("partial");
    b.Write("partial");
    throw Error("the writer failed half way");
  } catch (const Error&) {
  }
  EXPECT_EQ(test::ReadText(old_path), "old");
  EXPECT_FALSE(test::Exists(new_path));
  EXPECT_EQ(Names(dir.str()), std::set<std::string>{"old.txt"});
}

TEST(AtomicFile, AMissingDirectoryIsAnErrorNamingTheFile) {
  test::TempDir dir;
  const std::string path = dir / "no/such/dir/out.json";
  test::ExpectErrorContaining([&] { WriteFileAtomically(path, "{}"); },
                              {path, "cannot open for writing"});
  EXPECT_TRUE(Names(dir.str()).empty());
}

// Every writer of module io: a write that fails half way throws naming the file and leaves
// neither a truncated file under the final name nor a temporary; an older file stays as it was.
TEST(AtomicFile, AFailedWriteLeavesNoFileUnderTheFinalName) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> uniform(0.5f, 5.0f);
  PointCloud cloud;
  for (int i = 0; i < 4000; ++i)
    cloud.points.emplace_back(uniform(rng), uniform(rng), uniform(rng));
  TriangleMesh mesh;
  mesh.vertices = cloud.points;
  for (int i = 0; i + 2 < 4000; i += 3) mesh.faces.push_back({i, i + 1, i + 2});
  GaussianCloud gaussians;
  for (const auto& p : cloud.points) {
    gaussians.positions.push_back(p);
    gaussians.f_dc.emplace_back(0.1f, 0.2f, 0.3f);
    gaussians.opacity_logits.push_back(0.5f);
    gaussians.log_scales.emplace_back(-3.0f, -3.0f, -3.0f);
    gaussians.rotations.emplace_back(1.0f, 0.0f, 0.0f, 0.0f);
  }
  DepthImage depth(160, 120);
  ImageF32 pfm(160, 120);
  for (size_t k = 0; k < depth.size(); ++k) depth.data()[k] = pfm.data()[k] = uniform(rng);
  Trajectory trajectory;
  for (int i = 0; i < 400; ++i)
    trajectory.push_back({i / 30.0, SE3(Quat::Identity(), Vec3(uniform(rng), 0.5, 0.25))});
  const std::vector<std::pair<std::string, std::function<void(const std::string&)>>> writers = {
      {"cloud.ply", [&](const std::string& p) { WritePointCloud(p, cloud, true); }},
      {"mesh.ply", [&](const std::string& p) { WriteTriangleMesh(p, mesh, false); }},
      {"gaussians.ply", [&](const std::string& p) { WriteGaussians(p, gaussians); }},
      {"000001.png", [&](const std::string& p) { WriteDepthPng(p, depth, 5000.0); }},
      {"disparity.pfm", [&](const std::string& p) { WritePfm(p, pfm); }},
      {"trajectory.txt", [&](const std::string& p) { WriteTumTrajectory(p, trajectory); }},
      {"metrics.json",
       [&](const std::string& p) { WriteFileAtomically(p, std::string(9000, ' ')); }},
  };
  for (const auto& [name, write] : writers) {
    for (const bool replace : {false, true}) {
      test::TempDir dir;
      const std::string path = dir / name;
      if (replace) test::WriteText(path, "the previous run's file");
      const std::string message = FailingBeyond(4096, [&] { write(path); });
      EXPECT_NE(message.find(path), std::string::npos) << name << ": " << message;
      EXPECT_NE(message.find("write failed"), std::string::npos) << name << ": " << message;
      if (replace) {
        EXPECT_EQ(test::ReadText(path), "the previous run's file") << name;
        EXPECT_EQ(Names(dir.str()), std::set<std::string>{name}) << name;
      } else {
        EXPECT_TRUE(Names(dir.str()).empty()) << name;
      }
      write(path);  // without the limit the same write succeeds
      EXPECT_GT(fs::file_size(path), 4096u) << name;
    }
  }
}

TEST(RemoveOutputs, RemovesTheOwnedFilesAndTheirTemporariesOnly) {
  test::TempDir dir;
  for (const char* f : {"trajectory.txt", ".trajectory.txt.tmp-4242", "notes.txt",
                        ".notes.txt.tmp-17", ".trajectory.txt.tmp-x", "trajectory.txt.bak"})
    test::WriteText(dir / f, "x");
  fs::create_directory(dir / "metrics.json");  // a folder is never an output file
  const auto owned = [](const std::string& n) {
    return n == "trajectory.txt" || n == "metrics.json";
  };
  EXPECT_EQ(RemoveOutputs(dir.str(), owned), 2);
  EXPECT_EQ(Names(dir.str()),
            (std::set<std::string>{"notes.txt", ".notes.txt.tmp-17", ".trajectory.txt.tmp-x",
                                   "trajectory.txt.bak", "metrics.json"}));
  EXPECT_EQ(RemoveOutputs(dir / "missing", owned), 0);
}

}  // namespace
}  // namespace nsl::io
