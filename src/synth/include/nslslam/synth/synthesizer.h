#pragma once
// Writes a whole structured-light sequence (own format): procedural preset or user mesh rendered
// with Embree, or a real Replica / TUM RGB-D sequence turned into SL (IR synthesised from its RGB
// and depth, as the paper built Replica-SL).

#include <functional>
#include <string>

#include "nslslam/core/enum_names.h"
#include "nslslam/core/rig.h"
#include "nslslam/core/thread_pool.h"
#include "nslslam/synth/sl_model.h"
#include "nslslam/synth/trajectory_gen.h"

namespace nsl::synth {

// How close to a real hand-held capture the rendered sequences are: kEasy is the clean tier
// (slow steady motion, exact calibration, fine dots, one instant per frame); kHandheld adds what
// a D435 in a hand does to the data (HandheldOptions). Converted sequences are always kEasy.
enum class Realism { kEasy, kHandheld };

}  // namespace nsl::synth

namespace nsl {
template <>
struct EnumNames<synth::Realism> {
  static constexpr std::pair<synth::Realism, const char*> kNames[] = {
      {synth::Realism::kEasy, "easy"}, {synth::Realism::kHandheld, "handheld"}};
};
}  // namespace nsl

namespace nsl::synth {

// The hand-held tier's parameters, each one effect (docs/synthesis.md says why each default).
struct HandheldOptions {
  // Motion: hand-held peaks (replace the trajectory's limits and tremor).
  double nominal_speed = 0.45;         // m/s
  double max_speed = 1.0;              // m/s, never exceeded
  double max_angular_speed_deg = 180;  // deg/s, never exceeded
  double jitter_position = 0.004;      // m, tremor amplitude
  double jitter_rotation_deg = 0.6;    // deg, tremor amplitude
  double jitter_max_hz = 6.0;          // tremor up to this frequency
  double fast_turn_rate_hz = 0.25;     // glances away and back per second
  double fast_turn_peak_deg_s = 140;   // their peak angular speed
  double fast_turn_deg = 50;           // their largest amplitude
  // The projector: the real D435's dot density and dot size (procedural "d435" pattern only),
  // in pixels at 848 px projector width (scaled with the width).
  double dot_spacing_px = 9.2;
  double dot_sigma_px = 1.4;
  // Motion blur: the IR and colour images average `subframes` renders spread evenly over the
  // exposure centred on the frame's timestamp (1 = no blur).
  int subframes = 3;
  double exposure_ms = 12.0;
  // The colour camera's clock runs `rgb_time_offset_ms` after the IR/depth camera's.
  double rgb_time_offset_ms = 15.0;
  // Auto-exposure: the IR (and, independently, colour) gain is `gain` times a slow variation of
  // relative amplitude `gain_drift` (periods 5-20 s) times a level redrawn in
  // [1 - gain_step, 1 + gain_step] at steps arriving at `gain_steps_hz`.
  double gain = 0.75;
  double gain_drift = 0.1;
  double gain_step = 0.15;
  double gain_steps_hz = 0.15;
  // Low light and ambient IR: these replace synth.sl.read_noise and synth.sl.alpha.
  double read_noise = 0.012;
  double alpha = 0.5;
  // Calibration error: the intrinsics (fx, fy of every camera) and the baseline written to
  // sequence.yaml differ from those rendered with by this relative amount (signs from the seed).
  double calibration_error = 0.004;
  // Dark materials: this fraction of the scene's materials reflects only `dark_reflectance` of
  // the projector's (and ambient) IR.
  double dark_fraction = 0.25;
  double dark_reflectance = 0.3;
  // Rolling shutter: an image's rows are exposed one after another over this readout time, row y
  // at the frame's time + readout * ((y + 0.5) / height - 0.5). The D435's colour camera rolls;
  // its IR imagers have a global shutter (0), a Kinect's or a D415's roll.
  double rgb_rolling_shutter_ms = 20.0;
  double ir_rolling_shutter_ms = 0.0;
  // Glossy materials: this fraction of the materials reflects `glossy_specular` of the light in a
  // normalised Blinn-Phong lobe of exponent `glossy_exponent`: highlights of the room's lights in
  // colour and IR that move with the view, saturated dots where a surface faces the projector,
  // fainter dots elsewhere.
  double glossy_fraction = 0.15;
  double glossy_specular = 0.5;
  double glossy_exponent = 50;

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("nominal_speed", nominal_speed, "typical camera speed (m/s)");
    v("max_speed", max_speed, "hard limit on the camera speed (m/s)");
    v("max_angular_speed_deg", max_angular_speed_deg, "hard limit on the rotation rate (deg/s)");
    v("jitter_position", jitter_position, "tremor amplitude (m)");
    v("jitter_rotation_deg", jitter_rotation_deg, "tremor amplitude (deg)");
    v("jitter_max_hz", jitter_max_hz, "highest tremor frequency (Hz)");
    v("fast_turn_rate_hz", fast_turn_rate_hz, "fast glances away and back per second (0 = none)");
    v("fast_turn_peak_deg_s", fast_turn_peak_deg_s, "peak rotation rate of a fast turn (deg/s)");
    v("fast_turn_deg", fast_turn_deg, "largest fast-turn amplitude (deg)");
    v("dot_spacing_px", dot_spacing_px, "d435 pattern: px per dot (sqrt of area) at 848 wide");
    v("dot_sigma_px", dot_sigma_px, "d435 pattern: dot Gaussian sigma (px) at 848 wide");
    v("subframes", subframes, "renders averaged over the exposure (1 = no motion blur)");
    v("exposure_ms", exposure_ms, "exposure time (ms) the sub-frames span");
    v("rgb_time_offset_ms", rgb_time_offset_ms, "colour camera time minus IR/depth time (ms)");
    v("gain", gain, "mean IR/colour gain relative to the calibrated exposure");
    v("gain_drift", gain_drift, "relative amplitude of the slow auto-exposure variation");
    v("gain_step", gain_step, "relative size of auto-exposure steps");
    v("gain_steps_hz", gain_steps_hz, "auto-exposure steps per second");
    v("read_noise", read_noise, "IR read noise std (replaces synth.sl.read_noise)");
    v("alpha", alpha, "ambient IR weight (replaces synth.sl.alpha)");
    v("calibration_error", calibration_error,
      "relative error of the written focal lengths and baseline");
    v("dark_fraction", dark_fraction, "fraction of materials that are dark in IR");
    v("dark_reflectance", dark_reflectance, "IR reflectance factor of the dark materials");
    v("rgb_rolling_shutter_ms", rgb_rolling_shutter_ms,
      "colour camera row readout time, first to last row (ms; 0 = global shutter)");
    v("ir_rolling_shutter_ms", ir_rolling_shutter_ms,
      "IR camera row readout time, first to last row (ms; 0 = global shutter)");
    v("glossy_fraction", glossy_fraction, "fraction of materials that are glossy");
    v("glossy_specular", glossy_specular,
      "share of a glossy material's reflection that is specular");
    v("glossy_exponent", glossy_exponent, "Blinn-Phong exponent of the glossy lobe");
  }
};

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
  Realism realism = Realism::kEasy;
  HandheldOptions handheld;  // used when realism is kHandheld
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
    v("realism", realism,
      "easy (clean) | handheld (hand-held motion, blur, real dot density, sensor and calibration "
      "errors; section synth.handheld)");
  }
};

struct SynthReport {
  int frames = 0;
  double beta = 0.0;
  double seconds = 0.0;
  int plane_segment_begin = -1, plane_segment_end = -1, loop_frame = -1;
  int skipped_frames = 0;  // converted sequences: frames without a ground-truth pose
  int fast_turns = 0;      // rendered sequences: fast turns in the trajectory
  Rig rig;                 // as written to sequence.yaml
  Rig rendered_rig;        // as rendered with (differs from rig by the calibration error)
};

// `base` with the hand-held tier's motion (limits, tremor, fast turns).
TrajectoryOptions HandheldTrajectory(const HandheldOptions& h, TrajectoryOptions base);

// The rig synthesised sequences use (RGB coincides with IR-left).
Rig MakeSynthRig(const SynthOptions& options, const PinholeCamera* rgb_override = nullptr);

// progress(done, total) is called after every frame. Throws nsl::Error on bad options or input.
SynthReport Synthesize(const SynthOptions& options, const std::string& out_dir, ThreadPool& pool,
                       const std::function<void(int, int)>& progress = {});

}  // namespace nsl::synth
