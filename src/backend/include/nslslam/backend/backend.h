#pragma once
// The windowed backend (the paper's Sec. 3.4): backend keyframes chosen by frame gap and motion,
// their ORB keypoints matched to the latest backend keyframes and verified geometrically
// (RANSAC on the 3D-3D pairs), landmarks built from matched observations and their depth and
// extended as tracks across keyframes, and a bundle adjustment over the latest `window`
// keyframes (older keyframes that see the window's landmarks are held fixed) with relative-pose
// factors from the front end between consecutive keyframes.
//
// THREADING. AddFrame decides in the caller's thread whether the frame is a backend keyframe (a
// cheap test of frame gap and motion) and, when it is, copies its images into a queue; the
// backend's own thread extracts the features, connects the keyframe and solves the window, so
// tracking does not wait for a solve (only when `max_queue` keyframes are already waiting).
// Finish drains the queue and stops the thread; the results (Corrected, KeyframePoses,
// Statistics) are read after it. A failure on the backend's thread is rethrown by the next
// AddFrame or Finish. With `threaded` false everything runs inside AddFrame (tests, debugging).

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "nslslam/backend/bundle_adjustment.h"
#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/map.h"
#include "nslslam/core/se3.h"
#include "nslslam/tracking/anchors.h"
#include "nslslam/tracking/cloud.h"
#include "nslslam/tracking/gicp.h"
#include "nslslam/tracking/options.h"

namespace nsl::backend {

struct BackendOptions {
  bool enabled = true;
  // How corrections reach tracking during the run: through the map's keyframes (soft | hard, the
  // map's policy for its Gaussians; see core/map.h) and the tracker's pose, or only the final
  // trajectory (none). Keyframes that moved less than feedback_min_m and feedback_min_deg are
  // left where they are.
  Feedback feedback = Feedback::kSoft;
  double feedback_min_m = 0.002;
  double feedback_min_deg = 0.1;
  // Backend keyframe: at least min_frames after the last one and at least min_translation_m or
  // min_rotation_deg of motion from it (the paper's 5 frames, 0.08 m, 20 deg).
  int min_frames = 5;
  double min_translation_m = 0.08;
  double min_rotation_deg = 20.0;
  bool window_ba = false;  // the windowed bundle adjustment after each keyframe
  int window = 20;         // keyframes optimised together
  // The window's solve stays cheap: at most window_max_landmarks landmarks (shared out evenly over
  // the window's keyframes, the longest tracks first) and window_iterations solver iterations.
  int window_max_landmarks = 600;
  int window_iterations = 5;
  int match_keyframes = 4;         // each new keyframe is matched to this many previous ones
  int min_inliers = 12;            // RANSAC inliers for a verified keyframe pair
  double ransac_threshold = 0.05;  // m, 3D-3D
  int ransac_iterations = 256;
  double match_ratio = 0.8;
  // Front-end odometry between consecutive keyframes: its standard deviation per metre and per
  // radian of the relative motion, plus a floor (the front end's drift grows with the motion).
  double odometry_sigma_m = 0.01;
  double odometry_sigma_rad = 0.005;
  BaOptions ba;
  // Loop closure beyond the window: keyframes at least loop_min_gap keyframes older whose
  // optimised pose lies within loop_radius_m and loop_max_angle_deg of the new one are candidates
  // (the nearest loop_candidates); a candidate whose ORB matches give at least loop_min_inliers
  // RANSAC inliers and a relative pose within loop_max_correction_* of the current estimate is a
  // loop: a relative-pose factor, then a pose graph over all keyframes. The correction bound is
  // what tells a revisit from a repeated structure elsewhere (the same furniture one step over).
  bool loop_closure = true;
  int loop_min_gap = 20;
  double loop_radius_m = 1.0;
  double loop_max_angle_deg = 45.0;
  int loop_candidates = 3;
  int loop_min_inliers = 40;
  double loop_max_correction_m = 0.5;
  double loop_max_correction_deg = 20.0;
  double loop_sigma_m = 0.03;
  double loop_sigma_rad = 0.01;
  // The RANSAC pose of a loop is refined by GICP between the two keyframes' depth clouds (the
  // keypoints' depth is the least reliable depth there is: corners sit on edges); a refinement
  // with less overlap than this, or moving farther than loop_refine_max_m from RANSAC, refuses the
  // loop. false keeps the RANSAC pose.
  bool loop_refine = true;
  double loop_refine_min_overlap = 0.3;
  double loop_refine_max_m = 0.1;
  // A refined loop's information is its depth alignment's Hessian, scaled so that its best
  // constrained translation has loop_sigma_m: directions the depth leaves weak stay weak (a wall
  // and a floor say nothing along their common line). false: the fixed loop sigmas.
  bool loop_hessian_information = true;
  tracking::CloudOptions loop_cloud;
  bool threaded = true;
  int max_queue = 8;  // keyframes waiting for the backend's thread before AddFrame waits

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("enabled", enabled, "run the windowed bundle adjustment backend");
    v("feedback", feedback, "how corrections reach tracking: soft | hard (through the map) | none");
    v("feedback_min_m", feedback_min_m, "feedback: keyframes moved less than this stay (m)");
    v("feedback_min_deg", feedback_min_deg, "feedback: keyframes turned less than this stay (deg)");
    v("min_frames", min_frames, "backend keyframe: at least this many frames after the last");
    v("min_translation_m", min_translation_m, "backend keyframe: or this much translation (m)");
    v("min_rotation_deg", min_rotation_deg, "backend keyframe: or this much rotation (deg)");
    v("window_ba", window_ba, "bundle-adjust the latest keyframes after each new one");
    v("window", window, "keyframes optimised together");
    v("window_max_landmarks", window_max_landmarks,
      "window BA: at most this many landmarks (longest tracks, shared over the keyframes)");
    v("window_iterations", window_iterations, "window BA: solver iterations");
    v("match_keyframes", match_keyframes, "a new keyframe is matched to this many previous ones");
    v("min_inliers", min_inliers, "RANSAC inliers for a verified keyframe pair");
    v("ransac_threshold", ransac_threshold, "RANSAC inlier distance, 3D-3D (m)");
    v("ransac_iterations", ransac_iterations, "RANSAC hypotheses per keyframe pair");
    v("match_ratio", match_ratio, "descriptor ratio test");
    v("odometry_sigma_m", odometry_sigma_m, "odometry factor: translation std (m)");
    v("odometry_sigma_rad", odometry_sigma_rad, "odometry factor: rotation std (rad)");
    v("ba_max_iterations", ba.max_iterations, "bundle adjustment: solver iterations");
    v("ba_loss", ba.loss, "bundle adjustment: robust loss (huber | cauchy)");
    v("ba_pixel_sigma", ba.pixel_sigma, "bundle adjustment: keypoint noise (px)");
    v("ba_loss_scale", ba.loss_scale, "bundle adjustment: robust loss scale (sigmas)");
    v("ba_range_sigma_1m", ba.range_sigma_1m,
      "bundle adjustment: depth range noise at 1 m (m; grows with r^2)");
    v("ba_threads", ba.threads, "bundle adjustment: solver threads");
    v("loop_closure", loop_closure, "close loops beyond the window with a pose graph");
    v("loop_min_gap", loop_min_gap, "loop candidates: at least this many keyframes older");
    v("loop_radius_m", loop_radius_m, "loop candidates: within this distance (m)");
    v("loop_max_angle_deg", loop_max_angle_deg, "loop candidates: within this rotation (deg)");
    v("loop_candidates", loop_candidates, "loop candidates verified per keyframe (nearest)");
    v("loop_min_inliers", loop_min_inliers, "RANSAC inliers for a verified loop");
    v("loop_max_correction_m", loop_max_correction_m,
      "a loop moving the relative pose by more than this is refused (m)");
    v("loop_max_correction_deg", loop_max_correction_deg,
      "a loop moving the relative pose by more than this is refused (deg)");
    v("loop_sigma_m", loop_sigma_m, "loop factor: translation std (m)");
    v("loop_sigma_rad", loop_sigma_rad, "loop factor: rotation std (rad)");
    v("loop_refine", loop_refine, "refine a loop's pose by GICP between the keyframes' depth");
    v("loop_refine_min_overlap", loop_refine_min_overlap,
      "loop refinement: least fraction of points with a correspondence");
    v("loop_refine_max_m", loop_refine_max_m,
      "loop refinement: a refined pose farther than this from RANSAC refuses the loop (m)");
    v("loop_hessian_information", loop_hessian_information,
      "weight a refined loop by its depth alignment's Hessian (false: the fixed sigmas)");
    v("loop_cloud_voxel", loop_cloud.voxel_size, "loop refinement: depth cloud voxel (m)");
    v("threaded", threaded, "solve on the backend's own thread (false: inside the caller)");
    v("max_queue", max_queue, "keyframes waiting for the backend's thread before tracking waits");
  }
};

struct BackendStatistics {
  int keyframes = 0;
  int landmarks = 0;
  int observations = 0;
  int verified_pairs = 0;
  int rejected_pairs = 0;
  int solves = 0;
  std::vector<double> solve_ms;
  std::vector<int> solve_landmarks;  // landmarks in each window solve
  int loop_candidates = 0;           // candidates verified
  int loops = 0;                     // accepted
  int loops_refused = 0;             // verified geometrically but beyond the correction bound
  int loops_unrefined = 0;           // refused by the depth refinement
  std::vector<double> pose_graph_ms;
  double caller_wait_ms = 0;  // time AddFrame waited for a full queue
};

// The backend's keyframes as of its latest published state, from which every frame's pose along
// the backend is composed.
struct KeyframeCorrections {
  uint64_t version = 0;        // grows with every solve that moved keyframes (0: none yet)
  std::vector<int> frames;     // in order
  std::vector<SE3> tracked;    // world_from_cam as AddFrame gave it
  std::vector<SE3> optimised;  // world_from_cam after the latest solve
  // The frame's pose along the backend: its reference (latest, not later) keyframe's optimised
  // pose composed with the frame's tracked pose relative to that keyframe's tracked pose; the
  // tracked pose itself before the first keyframe.
  SE3 Corrected(int frame, const SE3& tracked_world_from_cam) const;
};

class Backend {
 public:
  Backend(const PinholeCamera& camera, const BackendOptions& options);
  ~Backend();
  Backend(const Backend&) = delete;
  Backend& operator=(const Backend&) = delete;

  // Offers a tracked frame; returns true when it became a backend keyframe (queued for the
  // backend's thread, or processed at once when not threaded). Frames must come in order.
  // depth_from_rgb: the depth instant's camera (world_from_cam's) from the colour exposure's, as
  // the front end estimated it (TrackingResult::depth_from_rgb): keypoints are placed and
  // reprojected with it. rgb_shutter: the colour camera's rolling shutter over the frame
  // (TrackingResult::rgb_shutter); keypoints are moved to the middle row's instant with it.
  bool AddFrame(int frame, const SE3& world_from_cam, const ImageRgb8& rgb, const DepthImage& depth,
                const SE3& depth_from_rgb = SE3(),
                const tracking::RollingShutter& rgb_shutter = {});
  // Processes every queued keyframe and stops the thread (idempotent; a failure of the backend's
  // thread is rethrown by every call).
  void Finish();

  // The keyframes the backend has processed so far, as of its latest solve (any thread, any time;
  // never null). What feedback reads during the run.
  std::shared_ptr<const KeyframeCorrections> Corrections() const;
  // After Finish (throws nsl::Error before): every frame's pose along the backend
  // (KeyframeCorrections::Corrected over all keyframes).
  SE3 Corrected(int frame, const SE3& tracked_world_from_cam) const;
  // The keyframes' frames and optimised poses, in order.
  std::vector<int> KeyframeFrames() const;
  std::vector<SE3> KeyframePoses() const;
  const BackendStatistics& Statistics() const;

 private:
  struct Keyframe;
  struct Job {
    int frame = -1;
    SE3 world_from_cam;
    ImageRgb8 rgb;
    DepthImage depth;
    SE3 depth_from_rgb;
    tracking::RollingShutter rgb_shutter;
  };
  bool IsKeyframe(int frame, const SE3& pose) const;
  void Process(Job job);  // the backend's thread (or the caller's when not threaded)
  void Connect(size_t k);
  // Verifies loop candidates for keyframe k; true when a loop factor was added.
  bool DetectLoop(size_t k);
  void OptimisePoseGraph();
  // GICP of cur's depth cloud against old's from RANSAC's old_from_cur; nullopt when refused.
  std::optional<tracking::GicpResult> RefineLoop(const Keyframe& old, const Keyframe& cur,
                                                 const SE3& old_from_cur) const;
  // A loop factor's square-root information: fixed sigmas, or its refinement's Hessian.
  Mat6 LoopInformation(const tracking::GicpResult* refined) const;
  void OptimiseWindow();
  // The window's landmarks (keyframes [start, end)): every one, or window_max_landmarks of them;
  // in no particular order.
  std::vector<int> WindowLandmarks(size_t start) const;
  // The front end's relative motion between keyframes a < b as a factor (problem indices ia, ib).
  BaRelativePose Odometry(size_t a, size_t b, int ia, int ib) const;
  void Loop();
  // Publishes the keyframes' poses for Corrections(); moved: a solve changed them.
  void PublishCorrections(bool moved);
  void RethrowFailure();
  void RequireFinished(const char* what) const;

  PinholeCamera camera_;
  BackendOptions options_;
  // The caller's side: the last keyframe as AddFrame decided it.
  int last_frame_ = -1, last_keyframe_frame_ = -1;
  SE3 last_keyframe_pose_;
  bool finished_ = false;
  // The backend thread's side (read by the caller only after Finish).
  tracking::FeatureExtractor extractor_;
  std::vector<std::unique_ptr<Keyframe>> keyframes_;
  std::vector<Vec3> landmarks_;
  std::vector<size_t> landmark_owner_;  // the keyframe whose observation created it
  struct LoopEdge {
    size_t i, j;  // keyframes, i older
    SE3 i_from_j;
    Mat6 sqrt_information;
  };
  std::vector<LoopEdge> loops_;
  BackendStatistics stats_;
  // The queue between the two.
  mutable std::mutex mutex_;  // guards queue_, stop_, failure_, caller_wait_ms_, corrections_
  std::shared_ptr<const KeyframeCorrections> corrections_;
  std::condition_variable changed_;
  std::deque<Job> queue_;
  bool stop_ = false;
  std::exception_ptr failure_;
  double caller_wait_ms_ = 0;
  std::thread thread_;
};

}  // namespace nsl::backend
