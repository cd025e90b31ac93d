#include "nslslam/io/config.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "nslslam/core/thread_pool.h"
#include "nslslam/io/sequence.h"
#include "test_util.h"

namespace nsl::config {
namespace {

using test::ExpectErrorContaining;

struct DemoOptions {
  int iterations = 10;
  double threshold = 0.05;
  bool enabled = true;
  std::string mode = "soft";
  void Validate() const {
    Require(iterations > 0, "iterations must be positive, got ", iterations);
    Require(mode == "soft" || mode == "hard", "mode must be soft or hard");
  }
  template <typename V>
  void VisitFields(V&& v) {
    v("iterations", iterations, "how many");
    v("threshold", threshold, "metres");
    v("enabled", enabled, "");
    v("mode", mode, "soft | hard");
  }
};

struct Fixture {
  ThreadOptions threads;
  DemoOptions demo;
  std::vector<Section> sections{MakeSection("threads", threads), MakeSection("demo.inner", demo)};
};

TEST(Config, DefaultsComeFromTheStructAndYamlOverrides) {
  Fixture f;
  LoadYamlText("threads:\n  num_threads: 3\ndemo:\n  inner:\n    threshold: 0.1\n    mode: hard\n",
               "cfg.yaml", f.sections);
  EXPECT_EQ(f.threads.num_threads, 3);
  EXPECT_DOUBLE_EQ(f.demo.threshold, 0.1);
  EXPECT_EQ(f.demo.mode, "hard");
  EXPECT_EQ(f.demo.iterations, 10);  // untouched default
  ApplyOverride("demo.inner.enabled=false", f.sections);
  ApplyOverride("demo.inner.iterations=7", f.sections);
  EXPECT_FALSE(f.demo.enabled);
  EXPECT_EQ(f.demo.iterations, 7);
  EXPECT_NO_THROW(ValidateAll(f.sections));
}

TEST(Config, DumpIsLoadableAndRoundTrips) {
  Fixture f;
  f.demo.threshold = 0.125;
  f.demo.mode = "hard";
  const std::string yaml = DumpYaml(f.sections);
  EXPECT_NE(yaml.find("demo:\n  inner:\n    iterations: 10  # how many"), std::string::npos)
      << yaml;
  Fixture g;
  LoadYamlText(yaml, "dump", g.sections);
  EXPECT_DOUBLE_EQ(g.demo.threshold, 0.125);
  EXPECT_EQ(g.demo.mode, "hard");
}

TEST(Config, UnknownKeysAndBadValuesAreNamed) {
  Fixture f;
  ExpectErrorContaining(
      [&] { LoadYamlText("demo:\n  inner:\n    nope: 1\n", "c.yaml", f.sections); },
      {"c.yaml", "unknown key", "demo.inner.nope"});
  ExpectErrorContaining([&] { LoadYamlText("tracking:\n  x: 1\n", "c.yaml", f.sections); },
                        {"c.yaml", "unknown section", "tracking"});
  ExpectErrorContaining(
      [&] { LoadYamlText("demo:\n  inner:\n    iterations: 2.5\n", "c.yaml", f.sections); },
      {"c.yaml", "demo.inner.iterations", "integer", "2.5"});
  ExpectErrorContaining([&] { ApplyOverride("demo.inner.threshold=abc", f.sections); },
                        {"demo.inner.threshold", "number", "abc"});
  ExpectErrorContaining([&] { ApplyOverride("demo.inner.enabled=maybe", f.sections); },
                        {"demo.inner.enabled", "true or false"});
  ExpectErrorContaining([&] { ApplyOverride("threads.foo=1", f.sections); },
                        {"unknown key", "threads.foo"});
  ExpectErrorContaining([&] { ApplyOverride("novalue", f.sections); }, {"section.key=value"});
  ExpectErrorContaining([&] { LoadYamlText("demo: [1, 2\n", "c.yaml", f.sections); },
                        {"c.yaml", "invalid YAML"});
  ApplyOverride("demo.inner.iterations=-1", f.sections);
  ExpectErrorContaining([&] { ValidateAll(f.sections); }, {"demo.inner.iterations must be"});
  ExpectErrorContaining([&] { LoadYamlFile("/nonexistent/c.yaml", f.sections); },
                        {"/nonexistent/c.yaml"});
}

// SetField is --set with the caller's name for the source (a command's flag).
TEST(Config, SetFieldNamesItsSource) {
  Fixture f;
  SetField("demo.inner.threshold", "0.25", "--threshold", f.sections);
  EXPECT_DOUBLE_EQ(f.demo.threshold, 0.25);
  for (const char* bad : {"nan", "inf", "-inf", "abc", ""})
    ExpectErrorContaining([&] { SetField("demo.inner.threshold", bad, "--threshold", f.sections); },
                          {"--threshold: demo.inner.threshold: expected a number"});
  ExpectErrorContaining([&] { SetField("demo.inner.nope", "1", "--nope", f.sections); },
                        {"--nope: unknown key 'demo.inner.nope'"});
  const Field* field = FindField(f.sections, "demo.inner.iterations");
  ASSERT_NE(field, nullptr);
  EXPECT_EQ(field->name, "iterations");
  EXPECT_EQ(FindField(f.sections, "demo.inner.nope"), nullptr);
  EXPECT_EQ(FindField(f.sections, "iterations"), nullptr);
}

TEST(Config, SequenceOptionsValidateNamesFields) {
  io::SequenceOptions o;
  o.tum_max_dt = 0;
  ExpectErrorContaining([&] { o.Validate(); }, {"tum_max_dt must be positive"});
}

// A validator names its fields relative to its struct, an aggregate adds the member's name, and
// ValidateAll the section's: the message names the field as the user writes it.
struct AnchorLike {
  int max_keypoints = 2048;
  void Validate() const {
    Require(max_keypoints >= 10 && max_keypoints <= 100000,
            "max_keypoints must be in [10, 100000]");
  }
  template <typename V>
  void VisitFields(V&& v) {
    v("max_keypoints", max_keypoints, "keypoints per image");
  }
};

struct TrackerLike {  // binds its own field and validates its member too (as depth and depth.sgm)
  bool anchors = true;
  AnchorLike anchor;
  void Validate() const {
    WithPrefix("anchor", [&] { anchor.Validate(); });
  }
  template <typename V>
  void VisitFields(V&& v) {
    v("anchors", anchors, "use the anchor term");
  }
};

TEST(Config, ValidateAllPrefixesTheSectionName) {
  auto message = [](const std::function<void()>& validate) {
    try {
      validate();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  AnchorLike anchor;
  std::vector<Section> flat{MakeSection("tracking.anchor", anchor)};
  EXPECT_EQ(message([&] { ValidateAll(flat); }), "no error");
  ApplyOverride("tracking.anchor.max_keypoints=5", flat);
  EXPECT_EQ(message([&] { anchor.Validate(); }), "max_keypoints must be in [10, 100000]");
  EXPECT_EQ(message([&] { ValidateAll(flat); }),
            "tracking.anchor.max_keypoints must be in [10, 100000]");

  // The parent section's check reaches the member first, with the same name.
  TrackerLike tracker;
  std::vector<Section> nested{MakeSection("tracking", tracker),
                              MakeSection("tracking.anchor", tracker.anchor)};
  ApplyOverride("tracking.anchor.max_keypoints=5", nested);
  EXPECT_EQ(message([&] { tracker.Validate(); }), "anchor.max_keypoints must be in [10, 100000]");
  EXPECT_EQ(message([&] { ValidateAll(nested); }),
            "tracking.anchor.max_keypoints must be in [10, 100000]");
  EXPECT_EQ(message([&] { ValidateAll({nested[1]}); }),
            "tracking.anchor.max_keypoints must be in [10, 100000]");
}

}  // namespace
}  // namespace nsl::config
