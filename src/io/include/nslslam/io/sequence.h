#pragma once
// Sequences: the own structured-light format (docs/sequence_format.md), TUM RGB-D, Microsoft
// 7-Scenes, Replica as released with NICE-SLAM and RealSense stereo-IR recordings with a
// calibration file. OpenSequence() detects which one a directory holds.
//
// All formats reduce to one Sequence: a rig, a list of frames (timestamp + file names), optional
// ground truth (world_from_rgb), an optional reference trajectory, the projector pattern
// (projector mode) and the ground-truth surface (scene.ply) when present. Images are read lazily
// by Load(); every failure names the file.

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "nslslam/core/enum_names.h"
#include "nslslam/core/image.h"
#include "nslslam/core/rig.h"
#include "nslslam/core/trajectory.h"

namespace nsl::io {

// What to do with a colour image that is not registered to the depth camera (7-Scenes: two
// cameras, no published extrinsic). Anchors and the map read colour at depth pixels, so an
// unregistered image must be warped into the depth camera or not used at all.
enum class RgbRegistration {
  kWarp,  // reproject colour into the depth camera through rgb_camera and rgb_from_depth
  kDrop,  // no colour: tracking on depth alone (no anchors), an uncoloured map
  kAsIs,  // use the colour image as if it were registered (the error is the cameras' offset)
};

}  // namespace nsl::io

template <>
struct nsl::EnumNames<nsl::io::RgbRegistration> {
  static constexpr std::pair<io::RgbRegistration, const char*> kNames[] = {
      {io::RgbRegistration::kWarp, "warp"},
      {io::RgbRegistration::kDrop, "drop"},
      {io::RgbRegistration::kAsIs, "as_is"}};
};

namespace nsl::io {

struct SequenceOptions {
  // The default of TUM's associate.py.
  double tum_max_dt = 0.02;
  std::string tum_camera = "auto";
  // Replica has no timestamps: frame i is stamped i / replica_fps.
  double replica_fps = 30.0;
  double gt_max_gap = 0.1;
  // "fx fy cx cy" of the depth camera of an RGB-D sequence (TUM, 7-Scenes, Replica), "" = the
  // dataset's own; overrides tum_camera and a calibration file.
  std::string intrinsics;
  // A TUM-layout folder: an ORB-SLAM-style camera YAML (Camera.fx/fy/cx/cy, optional
  // Camera.width/height and DepthMapFactor); "" = <dir>/calibration.yaml when it exists.
  // A RealSense recording: its calibration (ir, baseline, ...; docs/sequence_format.md), required;
  // "" = <dir>/calibration.yaml.
  std::string calibration;
  RgbRegistration sevenscenes_rgb = RgbRegistration::kWarp;
  // The 7-Scenes colour camera "fx fy cx cy" and the transform rgb_from_depth "tx ty tz
  // [rx ry rz]" (metres, axis-angle radians). No extrinsic was published with the dataset: these
  // are the Kinect v1's nominal values (colour fx 525; the colour camera sits 2.5 cm to the
  // depth camera's +x, so a depth-frame point is at x - 0.025 in the colour frame). Measured on
  // redkitchen (1000 frames, ATE se3): 3.2 cm with these, 4.4 cm with +0.025, 3.9 cm with 0,
  // 6.6 cm with colour fx 585, 6.6 cm unwarped (as_is), 6.0 cm without colour (drop).
  std::string sevenscenes_rgb_camera = "525 525 320 240";
  std::string sevenscenes_rgb_from_depth = "-0.025 0 0";
  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("tum_max_dt", tum_max_dt, "TUM RGB-D: max rgb/depth timestamp difference (s)");
    v("tum_camera", tum_camera,
      "TUM RGB-D intrinsics: auto (from the folder name) | fr1 | fr2 | fr3 | ros");
    v("replica_fps", replica_fps, "Replica: frame rate used for timestamps (Hz)");
    v("gt_max_gap", gt_max_gap, "max gap between ground-truth samples to interpolate a pose (s)");
    v("intrinsics", intrinsics,
      "RGB-D depth camera 'fx fy cx cy' (px), overriding the dataset's; empty = the dataset's");
    v("calibration", calibration,
      "TUM layout: ORB-SLAM-style camera YAML (Camera.fx ...); RealSense layout: its calibration "
      "(ir, baseline, ...); empty = <dir>/calibration.yaml");
    v("sevenscenes_rgb", sevenscenes_rgb, "7-Scenes: colour not registered to depth");
    v("sevenscenes_rgb_camera", sevenscenes_rgb_camera,
      "7-Scenes: colour camera 'fx fy cx cy' (px) for warp");
    v("sevenscenes_rgb_from_depth", sevenscenes_rgb_from_depth,
      "7-Scenes: colour camera from depth camera 'tx ty tz [rx ry rz]' (m, rad) for warp");
  }
};

enum FramePart : unsigned {
  kIrLeft = 1u,
  kIrRight = 2u,
  kRgb = 4u,
  kDepthGt = 8u,
  kSensorDepth = 16u,
  kAllParts = 31u,
};

struct Frame {
  int index = 0;
  double timestamp = 0.0;
  ImageU8 ir_left;   // empty when absent or not requested
  ImageU8 ir_right;  // stereo mode
  ImageRgb8 rgb;
  DepthImage depth_gt;      // metres, RGB frame, 0 = none
  DepthImage sensor_depth;  // metres, RGB frame, 0 = none
};

struct FrameFiles {
  double timestamp = 0.0;
  std::string ir_left, ir_right, rgb, depth_gt, sensor_depth;  // absolute paths, "" = absent
};

class Sequence {
 public:
  std::string format;  // "nslslam-sl" | "tum-rgbd" | "7scenes" | "replica" | "realsense"
  std::string root;
  Rig rig;
  std::vector<FrameFiles> frames;
  double depth_gt_scale = 5000.0;  // PNG units per metre
  double sensor_depth_scale = 5000.0;
  uint16_t sensor_depth_missing = 0;  // a raw value that also means no depth (7-Scenes: 65535)
  // Images recorded by a camera other than the rig's RGB one, registered on Load: `camera` is the
  // camera whose files they are, rgb_from_depth the colour camera from the depth camera.
  struct Unregistered {
    PinholeCamera camera;
    SE3 rgb_from_depth;
  };
  // Colour from another camera, warped into the depth camera (7-Scenes with warp).
  std::optional<Unregistered> rgb_warp;
  // Sensor depth recorded in another camera than the RGB one (a RealSense's depth/ is in IR-left),
  // forward-warped into the RGB camera as the decoders register theirs (core/depth_warp.h).
  std::optional<Unregistered> sensor_depth_warp;
  Trajectory groundtruth;  // world_from_rgb, as in the file (may be denser than the frames)
  Trajectory reference;    // optional reference tracker (e.g. T265)
  ImageU8 pattern;         // projector mode
  std::string scene_mesh;  // ground-truth surface file, "" = none
  double gt_max_gap = 0.1;

  int size() const { return static_cast<int>(frames.size()); }
  bool has(FramePart part) const;
  // Ground-truth world_from_rgb at frame i, interpolated between the bracketing samples (no more
  // than gt_max_gap apart); nullopt when not covered.
  std::optional<SE3> GroundTruthPose(int i) const;
  // Loads the requested parts of frame i (parts that the sequence lacks stay empty).
  Frame Load(int i, unsigned parts = kAllParts) const;
};

// Detects the format (sequence.yaml | rgb.txt + depth.txt | frame-000000.depth.png +
// frame-000000.pose.txt | results/ + traj.txt | ir_left/ + ir_right/ or left.png) and opens it.
// Throws nsl::Error naming the directory or file at fault.
Sequence OpenSequence(const std::string& dir, const SequenceOptions& options = {});
Sequence OpenSlSequence(const std::string& dir, const SequenceOptions& options = {});
Sequence OpenTumRgbd(const std::string& dir, const SequenceOptions& options = {});
Sequence OpenSevenScenes(const std::string& dir, const SequenceOptions& options = {});
Sequence OpenReplica(const std::string& dir, const SequenceOptions& options = {});
// A RealSense stereo-IR recording (mode stereo): ir_left/ + ir_right/ + optional depth/, rgb/ and
// timestamps.txt, or one pair left.png + right.png + optional camera_depth_mm.png; the
// calibration from options.calibration or <dir>/calibration.yaml (docs/sequence_format.md).
Sequence OpenRealSense(const std::string& dir, const SequenceOptions& options = {});
// "nslslam-sl", "tum-rgbd", "7scenes", "replica", "realsense", or "" when nothing is recognised.
std::string DetectSequenceFormat(const std::string& dir);

// Writes a sequence in the own format. The directory is created; an existing sequence.yaml is
// removed first, and the new one is written by Finish() only, so an interrupted writer never
// leaves a sequence that looks complete.
class SlSequenceWriter {
 public:
  SlSequenceWriter(std::string dir, Rig rig, double depth_scale = 5000.0);
  const std::string& dir() const { return dir_; }
  void WritePattern(const ImageU8& pattern);
  // Frames must come in order 0, 1, 2, ...; sizes must match the rig's cameras. frame.timestamp
  // must be finite and increase strictly from frame to frame (i / fps for a uniform sequence).
  void WriteFrame(const Frame& frame);
  // WriteFrame in two steps, for a caller that encodes the images on its own threads: this
  // checks and records the frame as WriteFrame does (so the next frame may follow at once) and
  // returns one job per image file, independent of each other (any order, any thread; together
  // they write what WriteFrame writes). `frame` must outlive the jobs, and all of them must have
  // run before Finish.
  std::vector<std::function<void()>> WriteFrameJobs(const Frame& frame);
  // Writes timestamps.txt (only when some frame is not at i / fps), groundtruth.txt (one row per
  // frame, stamped with the frame's timestamp; each pose's own stamp must agree within 1e-6 s),
  // reference.txt (if given) and sequence.yaml.
  void Finish(const Trajectory& groundtruth, const Trajectory& reference = {});

 private:
  std::string dir_;
  Rig rig_;
  double depth_scale_;
  int next_ = 0;
  unsigned parts_ = 0;
  bool has_pattern_ = false;
  std::vector<double> timestamps_;  // of the frames written so far
};

}  // namespace nsl::io
