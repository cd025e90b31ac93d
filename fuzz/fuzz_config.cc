// YAML configuration (config::LoadYamlText) over sections of every field type, nested sections
// included, then the checks and the dump that follow a load in the application.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz_util.h"
#include "nslslam/io/config.h"
#include "nslslam/io/sequence.h"

namespace {

struct Options {
  int count = 3;
  double ratio = 0.5;
  bool enabled = false;
  std::string name = "default";
  void Validate() const { nsl::Require(count >= 0, "count must be non-negative"); }
  template <typename V>
  void VisitFields(V&& v) {
    v("count", count, "an integer");
    v("ratio", ratio, "a number");
    v("enabled", enabled, "a flag");
    v("name", name, "a string");
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  nsl::io::SequenceOptions sequence;  // doubles, strings and an enum
  Options outer, inner;
  std::vector<nsl::config::Section> sections{nsl::config::MakeSection("sequence", sequence),
                                             nsl::config::MakeSection("outer", outer),
                                             nsl::config::MakeSection("outer.inner", inner)};
  nsl::fuzz::ExpectResultOrError([&] {
    nsl::config::LoadYamlText(text, "fuzz.yaml", sections);
    nsl::config::ValidateAll(sections);
    (void)nsl::config::DumpYaml(sections);
  });
  return 0;
}
