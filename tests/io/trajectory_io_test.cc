#include "nslslam/io/trajectory_io.h"

#include <gtest/gtest.h>

#include "nslslam/core/log.h"

#include "test_util.h"

namespace nsl::io {
namespace {

using test::ExpectErrorContaining;
using test::TempDir;

TEST(TrajectoryIo, RoundTripKeepsPosesAndQuaternionOrder) {
  TempDir dir;
  Trajectory t;
  for (int i = 0; i < 5; ++i) {
    Vec6 xi;
    xi << 0.1 * i, -0.2, 0.3, i, 2.0 - i, 0.5;
    t.push_back({1305031102.175304 + i / 30.0, SE3::Exp(xi)});
  }
  WriteTumTrajectory(dir / "t.txt", t, "test");
  const Trajectory r = ReadTumTrajectory(dir / "t.txt");
  ASSERT_EQ(r.size(), t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_NEAR(r[i].timestamp, t[i].timestamp, 1e-6);
    EXPECT_LT((r[i].world_from_cam.Matrix() - t[i].world_from_cam.Matrix()).norm(), 1e-8);
  }
}

TEST(TrajectoryIo, ReadsTumRowsInDiskOrderXyzw) {
  TempDir dir;
  // 90 degrees about z: qz = qw = sqrt(1/2); comma and tab separators are accepted like TUM.
  test::WriteText(dir / "t.txt",
                  "# comment\n\n2.0\t1 2 3 0 0 0.7071067811865476 0.7071067811865476\n"
                  "1.0,0,0,0,0,0,0,1\n");
  const Trajectory r = ReadTumTrajectory(dir / "t.txt");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_DOUBLE_EQ(r[0].timestamp, 1.0);  // sorted
  EXPECT_LT((r[1].world_from_cam * Vec3(1, 0, 0) - Vec3(1, 3, 3)).norm(), 1e-12);
}

TEST(TrajectoryIo, RejectsMalformedRowsNamingFileAndLine) {
  TempDir dir;
  const std::string p = dir / "bad.txt";
  ExpectErrorContaining([&] { ReadTumTrajectory(dir / "missing.txt"); }, {"missing.txt"});
  test::WriteText(p, "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n");
  ExpectErrorContaining([&] { ReadTumTrajectory(p); }, {"bad.txt:2", "8 fields"});
  test::WriteText(p, "1 0 0 0 0 0 0 1\n2 0 x 0 0 0 0 1\n");
  ExpectErrorContaining([&] { ReadTumTrajectory(p); }, {"bad.txt:2", "ty", "'x'"});
  test::WriteText(p, "1 0 0 nan 0 0 0 1\n");
  ExpectErrorContaining([&] { ReadTumTrajectory(p); }, {"bad.txt:1", "tz", "not finite"});
  test::WriteText(p, "1 0 0 0 0 0 0 0\n");
  ExpectErrorContaining([&] { ReadTumTrajectory(p); }, {"bad.txt:1", "zero norm"});
  // Finite components whose norm overflows would normalise to a zero rotation.
  test::WriteText(p, "1 0 0 0 0 0 0 1e200\n");
  ExpectErrorContaining([&] { ReadTumTrajectory(p); }, {"bad.txt:1", "norm is not finite"});
  // A repeated timestamp keeps the later row (TUM's tools read the file into a dict).
  test::WriteText(p, "2 5 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n1 2 0 0 0 0 0 1\n");
  std::vector<std::string> warnings;
  log::SetSink([&](log::Level, const std::string& m) { warnings.push_back(m); }, log::Level::kWarn);
  const Trajectory dup = ReadTumTrajectory(p);
  log::SetSink(nullptr);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("bad.txt: 1 repeated timestamp"), std::string::npos) << warnings[0];
  ASSERT_EQ(dup.size(), 3u);
  EXPECT_EQ(dup[0].timestamp, 1.0);
  EXPECT_EQ(dup[0].world_from_cam.Translation().x(), 2.0);
  EXPECT_EQ(dup[1].timestamp, 2.0);
  EXPECT_EQ(dup[2].timestamp, 3.0);
  test::WriteText(p, "1 0 0 0 0 0 0 1e999\n");
  ExpectErrorContaining([&] { ReadTumTrajectory(p); }, {"bad.txt:1", "qw"});
}

}  // namespace
}  // namespace nsl::io
