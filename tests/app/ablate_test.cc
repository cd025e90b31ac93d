// End-to-end checks of `nslslam ablate` and `nslslam sweep` on one tiny preset.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "test_util.h"

namespace nsl {
namespace {

namespace fs = std::filesystem;

int Lines(const std::string& text, const std::string& prefix) {
  int n = 0;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) n += line.rfind(prefix, 0) == 0 ? 1 : 0;
  return n;
}

bool Finite(const nlohmann::json& v) { return v.is_number() && std::isfinite(v.get<double>()); }

// 12 frames at 212x120: each run takes a second or two.
const std::string kTiny = " --presets room1 --frames 12 --size 212x120 --target depth";

TEST(AblateCli, ShardsRunEveryRowReuseTheSequenceAndSummarize) {
  test::TempDir dir;
  const std::string out = dir / "abl", log = dir / "log.txt";
  const std::string base = "--threads 2 ablate" + kTiny + " --depth sgm --out " + out;
  ASSERT_EQ(test::RunNslslam(base + " --shard 0/2", log), 0) << test::ReadText(log);
  EXPECT_NE(test::ReadText(log).find("synth: 12 frames of room1"), std::string::npos)
      << test::ReadText(log);
  const std::string yaml = out + "/sequences/easy/room1/sequence.yaml";
  ASSERT_TRUE(test::Exists(yaml));
  const auto written = fs::last_write_time(yaml);
  // The second shard finds the sequence complete and runs on it as it is.
  ASSERT_EQ(test::RunNslslam(base + " --shard 1/2", log), 0) << test::ReadText(log);
  EXPECT_NE(test::ReadText(log).find("reusing"), std::string::npos) << test::ReadText(log);
  EXPECT_EQ(test::ReadText(log).find("synth: 12 frames"), std::string::npos) << test::ReadText(log);
  EXPECT_EQ(fs::last_write_time(yaml), written);
  const auto s0 = nlohmann::json::parse(test::ReadText(out + "/ablation_shard_0_of_2.json"));
  EXPECT_EQ(s0["rows"].size(), 3u);  // entries 0, 2, 4

  ASSERT_EQ(test::RunNslslam(base + " --summarize", log), 0) << test::ReadText(log);
  const auto j = nlohmann::json::parse(test::ReadText(out + "/ablation.json"));
  EXPECT_EQ(j["command"], "ablate");
  EXPECT_EQ(j["failed"], 0);
  ASSERT_EQ(j["rows"].size(), 5u);
  for (int k = 0; k < 5; ++k) {
    const auto& r = j["rows"][k];
    EXPECT_EQ(r["sequence"], "room1");
    EXPECT_EQ(r["row"], k + 1);
    EXPECT_FALSE(r["name"].get<std::string>().empty());
    EXPECT_EQ(r["status"], "complete") << r.dump();
    EXPECT_EQ(r["frames"], 12);
    for (const char* key : {"ate_se3_rmse", "ate_first_frame_rmse", "fscore", "tracking_fps",
                            "seconds", "lost_frames"})
      EXPECT_TRUE(Finite(r[key])) << key << " of row " << k + 1 << ": " << r.dump();
    EXPECT_LT(r["ate_first_frame_rmse"].get<double>(), 0.5) << r.dump();
    EXPECT_TRUE(test::Exists(out + "/runs/room1/row" + std::to_string(k + 1) + "/metrics.json"));
  }
  // The backend's rows report loops and feedback events; rows 1 and 2 run without it.
  EXPECT_TRUE(j["rows"][0]["loops"].is_null());
  for (int k : {2, 3, 4}) EXPECT_TRUE(Finite(j["rows"][k]["feedback_events"])) << k;
  ASSERT_EQ(j["means"].size(), 5u);
  const std::vector<double> paper = {1.5460, 0.0280, 0.0188, 0.0265, 0.0155};
  for (int k = 0; k < 5; ++k) {
    EXPECT_TRUE(Finite(j["means"][k]["ate_first_frame_rmse"])) << k;
    EXPECT_TRUE(Finite(j["means"][k]["ate_se3_rmse"])) << k;
    EXPECT_EQ(j["means"][k]["complete"], 1);
    EXPECT_DOUBLE_EQ(j["means"][k]["paper"][0]["ate_first_frame_rmse"].get<double>(), paper[k]);
  }
  const std::string md = test::ReadText(out + "/ablation.md");
  for (int k = 1; k <= 5; ++k) EXPECT_EQ(Lines(md, "| " + std::to_string(k) + " | "), 1) << md;
  EXPECT_EQ(Lines(md, "| room1 | "), 6) << md;  // the per-sequence table and every run
  for (const char* text : {"1.5460 / 0.1529", "0.0155", "keeps one depth source", "| mean |"})
    EXPECT_NE(md.find(text), std::string::npos) << text << "\n" << md;
}

TEST(AblateCli, AFailedRunIsARowWithItsErrorAndBadFlagsAreOneLine) {
  test::TempDir dir;
  const std::string out = dir / "abl", log = dir / "log.txt";
  // Synthetic sequences have no sensor depth: every run fails, the table still comes.
  EXPECT_EQ(test::RunNslslam(
                "--threads 2 ablate" + kTiny + " --rows 1,3 --depth sensor --out " + out, log),
            1)
      << test::ReadText(log);
  const auto j = nlohmann::json::parse(test::ReadText(out + "/ablation.json"));
  EXPECT_EQ(j["failed"], 2);
  ASSERT_EQ(j["rows"].size(), 2u);
  EXPECT_EQ(j["rows"][1]["row"], 3);
  for (const auto& r : j["rows"]) {
    EXPECT_EQ(r["status"], "error");
    EXPECT_NE(r["error"].get<std::string>().find("sensor"), std::string::npos) << r.dump();
    EXPECT_TRUE(r["ate_first_frame_rmse"].is_null());
  }
  EXPECT_TRUE(j["means"][0]["ate_first_frame_rmse"].is_null());
  EXPECT_EQ(j["means"][0]["complete"], 0);
  const std::string md = test::ReadText(out + "/ablation.md");
  EXPECT_NE(md.find("Failed runs"), std::string::npos) << md;
  EXPECT_NE(md.find("| 1 | depth + mapper"), std::string::npos) << md;

  // Bad input fails before any synthesis or run, with one line naming the flag.
  const std::string bare = dir / "bare";
  for (const auto& [args, needle] : std::vector<std::pair<std::string, std::string>>{
           {"--depth wobbly", "--depth: unknown depth source 'wobbly'"},
           {"--rows 1,6", "--rows: row 6"},
           {"--rows 2,2", "--rows: row 2 is named twice"},
           {"--rows one", "--rows must be"},
           {"--presets room9", "--presets: unknown preset 'room9'"},
           {"--tier rough", "--tier must be one of"},
           {"--target map", "--target must be one of"},
           {"--size 12", "--size must be"},
           {"--frames 1", "--frames must be"},
           {"--shard 2/2", "--shard"}}) {
    const std::string cmd = "ablate " + args + " --out " + bare;
    EXPECT_EQ(test::RunNslslam(cmd, log), 1) << args << ": " << test::ReadText(log);
    const std::string text = test::ReadText(log);
    EXPECT_NE(text.find(needle), std::string::npos) << args << ": " << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << args << ": " << text;
    EXPECT_FALSE(test::Exists(bare + "/sequences")) << args;
  }
  EXPECT_EQ(test::RunNslslam("sweep --window middle --out " + bare, log), 1);
  EXPECT_NE(test::ReadText(log).find("--window must be one of"), std::string::npos)
      << test::ReadText(log);
  for (const char* help : {"ablate --help", "sweep --help"}) {
    EXPECT_EQ(test::RunNslslam(help, log), 0) << help;
    EXPECT_NE(test::ReadText(log).find("--presets"), std::string::npos) << help;
  }
}

TEST(AblateCli, SweepRunsTheDefaultAndEachFactorAtTwoValues) {
  test::TempDir dir;
  const std::string out = dir / "sweep", log = dir / "log.txt";
  ASSERT_EQ(test::RunNslslam("--threads 2 sweep" + kTiny + " --depth gt --out " + out, log), 0)
      << test::ReadText(log);
  const auto j = nlohmann::json::parse(test::ReadText(out + "/sweep.json"));
  EXPECT_EQ(j["command"], "sweep");
  EXPECT_EQ(j["window"], "tracking");
  ASSERT_EQ(j["rows"].size(), 9u);
  for (const auto& r : j["rows"]) {
    EXPECT_EQ(r["status"], "complete") << r.dump();
    EXPECT_TRUE(Finite(r["ate_first_frame_rmse"])) << r.dump();
    EXPECT_TRUE(test::Exists(out + "/runs/room1/" + r["run"].get<std::string>() + "/metrics.json"));
  }
  ASSERT_EQ(j["factors"].size(), 9u);
  std::set<std::string> values;
  for (const auto& f : j["factors"]) {
    EXPECT_TRUE(Finite(f["ate_first_frame_rmse"])) << f.dump();
    EXPECT_TRUE(Finite(f["ate_se3_rmse"])) << f.dump();
    EXPECT_TRUE(Finite(f["change_percent"])) << f.dump();
    EXPECT_EQ(f["complete"], 1);
    values.insert(f["value"].get<std::string>());
  }
  EXPECT_EQ(j["factors"][0]["factor"], "default");
  EXPECT_DOUBLE_EQ(j["factors"][0]["change_percent"].get<double>(), 0.0);
  for (const char* v :
       {"tracking.anchor.alpha_scale=0.5", "tracking.anchor.alpha_scale=2",
        "tracking.keyframes.window=15", "tracking.keyframes.window=45", "backend.min_frames=3",
        "backend.min_frames=8", "backend.min_translation_m=0.04, backend.min_rotation_deg=10",
        "backend.min_translation_m=0.12, backend.min_rotation_deg=30"})
    EXPECT_EQ(values.count(v), 1u) << v;
  const std::string md = test::ReadText(out + "/sweep.md");
  for (const char* line :
       {"| default | default |", "| anchor weight alpha (scale) | 0.5x |",
        "| keyframe window | 1.5x |", "| backend keyframe interval (frames) | 8 |",
        "| backend keyframe motion thresholds | 0.5x |"})
    EXPECT_EQ(Lines(md, line), 1) << line << "\n" << md;
  EXPECT_NE(md.find("tracking target"), std::string::npos) << md;  // which window, and why
  EXPECT_EQ(Lines(md, "| room1 | "), 10) << md;  // the per-sequence table and every run
}

}  // namespace
}  // namespace nsl
