#include "nslslam/io/config.h"

#include <gtest/gtest.h>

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
    Require(iterations > 0, "demo.inner.iterations must be positive, got ", iterations);
    Require(mode == "soft" || mode == "hard", "demo.inner.mode must be soft or hard");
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
  ExpectErrorContaining([&] { LoadYamlText("demo:\n  inner:\n    nope: 1\n", "c.yaml", f.sections); },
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
  ExpectErrorContaining([&] { ValidateAll(f.sections); }, {"demo.inner.iterations"});
  ExpectErrorContaining([&] { LoadYamlFile("/nonexistent/c.yaml", f.sections); },
                        {"/nonexistent/c.yaml"});
}

TEST(Config, SequenceOptionsValidateNamesFields) {
  io::SequenceOptions o;
  o.tum_max_dt = 0;
  ExpectErrorContaining([&] { o.Validate(); }, {"sequence.tum_max_dt"});
}

}  // namespace
}  // namespace nsl::config
