#include "nslslam/pipeline/depth_source.h"

#include <algorithm>

#include "nslslam/core/error.h"

namespace nsl::pipeline {
namespace {

class SequenceDepth : public DepthSource {
 public:
  SequenceDepth(std::string name, io::FramePart part) : name_(std::move(name)), part_(part) {}
  std::string name() const override { return name_; }
  unsigned parts() const override { return part_; }
  DepthImage Depth(const io::Frame& f) override {
    const DepthImage& d = part_ == io::kDepthGt ? f.depth_gt : f.sensor_depth;
    Require(!d.empty(), "depth source '", name_, "': frame ", f.index, " has no ",
            part_ == io::kDepthGt ? "depth_gt" : "sensor_depth", " image");
    return d;
  }

 private:
  std::string name_;
  io::FramePart part_;
};

DepthSourceFactory SequencePart(const std::string& name, io::FramePart part, const char* folder) {
  return
      [name, part, folder](const io::Sequence& seq, ThreadPool&) -> std::unique_ptr<DepthSource> {
        Require(seq.has(part), seq.root, ": --depth ", name, " needs ", folder,
                " depth, which this ", seq.format, " sequence does not have");
        return std::make_unique<SequenceDepth>(name, part);
      };
}

}  // namespace

DepthSourceRegistry DepthSourceRegistry::WithBuiltins() {
  DepthSourceRegistry r;
  r.Register("gt", "the sequence's ground-truth depth (depth_gt)",
             SequencePart("gt", io::kDepthGt, "ground-truth (depth_gt)"));
  r.Register("sensor", "the sequence's sensor depth (sensor_depth; TUM RGB-D depth)",
             SequencePart("sensor", io::kSensorDepth, "sensor (sensor_depth)"));
  return r;
}

void DepthSourceRegistry::Register(const std::string& name, const std::string& help,
                                   DepthSourceFactory factory) {
  Require(!name.empty() && factory, "depth source registry: empty name or factory");
  for (auto& e : entries_)
    if (e.name == name) {
      e = Entry{name, help, std::move(factory)};
      return;
    }
  entries_.push_back(Entry{name, help, std::move(factory)});
}

bool DepthSourceRegistry::Has(const std::string& name) const {
  return std::any_of(entries_.begin(), entries_.end(),
                     [&](const Entry& e) { return e.name == name; });
}

std::vector<std::string> DepthSourceRegistry::Names() const {
  std::vector<std::string> n;
  for (const auto& e : entries_) n.push_back(e.name);
  return n;
}

std::string DepthSourceRegistry::Help(const std::string& name) const {
  for (const auto& e : entries_)
    if (e.name == name) return e.help;
  return "";
}

void DepthSourceRegistry::RequireAvailable(const std::string& name) const {
  if (Has(name)) return;
  std::string avail;
  for (const auto& e : entries_) avail += (avail.empty() ? "" : ", ") + e.name;
  if (name == "sgm")
    Fail(
        "depth source 'sgm' is not built in this build (the SGM decoder of module "
        "nslslam::depth is not part of it); available: ",
        avail);
  if (name == "neural")
    Fail(
        "depth source 'neural' is not built in this build (the neural decoder of module "
        "nslslam::depth_neural is not part of it); available: ",
        avail);
  Fail("unknown depth source '", name, "'; available: ", avail);
}

std::unique_ptr<DepthSource> DepthSourceRegistry::Create(const std::string& name,
                                                         const io::Sequence& seq,
                                                         ThreadPool& pool) const {
  RequireAvailable(name);
  for (const auto& e : entries_)
    if (e.name == name) return e.factory(seq, pool);
  Fail("depth source '", name, "' has no factory");  // unreachable: RequireAvailable found it
}

}  // namespace nsl::pipeline
