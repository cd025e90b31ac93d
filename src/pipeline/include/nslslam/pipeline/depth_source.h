#pragma once
// Where the pipeline's metric depth comes from. A DepthSource turns a loaded frame into depth in
// the RGB camera (metres, 0 = none). Sources are created by name from a registry object (no
// global state): the built-ins are "gt" (the sequence's ground-truth depth) and "sensor" (its
// sensor_depth, e.g. TUM RGB-D); decoders from other modules ("sgm", "neural") register
// themselves into the registry the application builds, when they are part of the build.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/io/sequence.h"

namespace nsl::pipeline {

class DepthSource {
 public:
  virtual ~DepthSource() = default;
  virtual std::string name() const = 0;
  // The io::FramePart bits this source needs loaded.
  virtual unsigned parts() const = 0;
  // Depth for the frame (metres in the RGB camera, 0 = none). Throws nsl::Error when the frame
  // lacks what the source needs.
  virtual DepthImage Depth(const io::Frame& frame) = 0;
};

using DepthSourceFactory =
    std::function<std::unique_ptr<DepthSource>(const io::Sequence& sequence, ThreadPool& pool)>;

class DepthSourceRegistry {
 public:
  // A registry holding the built-in sources "gt" and "sensor".
  static DepthSourceRegistry WithBuiltins();
  // Adds or replaces a source.
  void Register(const std::string& name, const std::string& help, DepthSourceFactory factory);
  bool Has(const std::string& name) const;
  std::vector<std::string> Names() const;
  std::string Help(const std::string& name) const;
  // Throws nsl::Error for an unknown name; for a known decoder that this build lacks ("sgm",
  // "neural") the message says so and which module provides it. Commands that start many runs
  // (ablate, sweep) ask before their first, so that a name no run can use fails once.
  void RequireAvailable(const std::string& name) const;
  // RequireAvailable, then the source for the sequence.
  std::unique_ptr<DepthSource> Create(const std::string& name, const io::Sequence& sequence,
                                      ThreadPool& pool) const;

 private:
  struct Entry {
    std::string name, help;
    DepthSourceFactory factory;
  };
  std::vector<Entry> entries_;
};

}  // namespace nsl::pipeline
