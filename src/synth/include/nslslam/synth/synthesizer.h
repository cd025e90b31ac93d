#pragma once
// Writes a whole structured-light sequence (own format): procedural preset or user mesh rendered
// with Embree, or a real Replica / TUM RGB-D sequence turned into SL (IR synthesised from its RGB
// and depth, as the paper built Replica-SL).

#include <functional>
#include <string>

#include "nslslam/core/rig.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/synth/sl_model.h"
#include "nslslam/synth/trajectory_gen.h"

namespace nsl::synth {

struct SynthOptions {
  std::string preset = "room0";  // procedural scene (when mesh/from_* are empty)
  std::string mesh;              // user mesh (PLY or OBJ)
  std::string from_replica;      // Replica sequence directory (NICE-SLAM release)
  std::string from_tum;          // TUM RGB-D sequence directory
  int seed = 0;
  int frames = 300;
  double fps = 30.0;
  SlMode mode = SlMode::kProjector;
  int width = 848, height = 480;
  double hfov_deg = 75.0;
  double projector_baseline = 0.08;
  double stereo_baseline = 0.05;
  double stereo_projector_fov_scale = 1.25;  // stereo projector's field of view vs the cameras'
  std::string pattern = "d435";
  SlModelOptions sl;
  TrajectoryOptions trajectory;  // frames/fps/seed are taken from the fields above

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("mode", mode, "projector (IR-left + the known pattern) or stereo (an IR pair)");
    v("hfov_deg", hfov_deg, "horizontal field of view of the cameras (deg)");
    v("projector_baseline", projector_baseline, "projector mode: IR-left to projector (m)");
    v("stereo_baseline", stereo_baseline,
      "stereo mode: IR-left to IR-right (m); the projector sits between them");
    v("pattern", pattern, "d435 | kinect | path to a PNG pattern");
    v("fps", fps, "frame rate (Hz)");
  }
};

struct SynthReport {
  int frames = 0;
  double beta = 0.0;
  double seconds = 0.0;
  int plane_segment_begin = -1, plane_segment_end = -1, loop_frame = -1;
  int skipped_frames = 0;  // converted sequences: frames without a ground-truth pose
  Rig rig;
};

// The rig synthesised sequences use (RGB coincides with IR-left).
Rig MakeSynthRig(const SynthOptions& options, const PinholeCamera* rgb_override = nullptr);

// progress(done, total) is called after every frame. Throws nsl::Error on bad options or input.
SynthReport Synthesize(const SynthOptions& options, const std::string& out_dir, ThreadPool& pool,
                       const std::function<void(int, int)>& progress = {});

}  // namespace nsl::synth
