#include "nslslam/backend/backend.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/core/timer.h"
#include "nslslam/tracking/gicp.h"

namespace nsl::backend {

void BackendOptions::Validate() const {
  Require(min_frames >= 1, "min_frames must be at least 1, got ", min_frames);
  Require(std::isfinite(min_translation_m) && min_translation_m >= 0,
          "min_translation_m must be >= 0");
  Require(std::isfinite(min_rotation_deg) && min_rotation_deg >= 0,
          "min_rotation_deg must be >= 0");
  Require(window >= 2 && window <= 1000, "window must be in [2, 1000], got ", window);
  Require(window_max_landmarks >= 10, "window_max_landmarks must be at least 10, got ",
          window_max_landmarks);
  Require(window_iterations >= 1, "window_iterations must be at least 1, got ", window_iterations);
  Require(match_keyframes >= 1 && match_keyframes <= 50, "match_keyframes must be in [1, 50]");
  Require(min_inliers >= 3, "min_inliers must be at least 3");
  Require(ransac_threshold > 0, "ransac_threshold must be positive");
  Require(ransac_iterations >= 1, "ransac_iterations must be at least 1");
  Require(match_ratio > 0 && match_ratio <= 1, "match_ratio must be in (0, 1]");
  Require(odometry_sigma_m > 0 && odometry_sigma_rad > 0, "odometry sigmas must be positive");
  Require(max_queue >= 1 && max_queue <= 1000, "max_queue must be in [1, 1000], got ", max_queue);
  Require(loop_min_gap >= 1, "loop_min_gap must be at least 1");
  Require(std::isfinite(loop_radius_m) && loop_radius_m > 0, "loop_radius_m must be positive");
  Require(std::isfinite(loop_max_angle_deg) && loop_max_angle_deg > 0 && loop_max_angle_deg <= 180,
          "loop_max_angle_deg must be in (0, 180]");
  Require(loop_candidates >= 1, "loop_candidates must be at least 1");
  Require(loop_min_inliers >= 3, "loop_min_inliers must be at least 3");
  Require(loop_max_correction_m > 0 && loop_max_correction_deg > 0,
          "loop_max_correction_m and loop_max_correction_deg must be positive");
  Require(loop_sigma_m > 0 && loop_sigma_rad > 0, "loop sigmas must be positive");
  Require(loop_refine_min_overlap >= 0 && loop_refine_min_overlap <= 1,
          "loop_refine_min_overlap must be in [0, 1]");
  Require(loop_refine_max_m > 0, "loop_refine_max_m must be positive");
  Require(std::isfinite(feedback_min_m) && feedback_min_m >= 0 && std::isfinite(feedback_min_deg) &&
              feedback_min_deg >= 0,
          "feedback_min_m and feedback_min_deg must be >= 0");
  WithPrefix("loop_cloud", [&] { loop_cloud.Validate(); });
  WithPrefix("ba", [&] { ba.Validate(); });
}

struct Backend::Keyframe {
  int frame = -1;
  SE3 tracked;                    // world_from_cam from the front end
  SE3 optimised;                  // world_from_cam after the latest bundle adjustment that moved it
  tracking::FeatureSet features;  // points at the depth instant, pixels of the colour exposure
  SE3 rgb_from_cam;               // the colour exposure from the depth instant
  std::vector<int> landmark;      // per feature, -1 = none
  tracking::PreparedCloud cloud;  // camera frame, for loop refinement
};

Backend::Backend(const PinholeCamera& camera, const BackendOptions& options)
    : camera_(camera),
      options_(options),
      extractor_(tracking::AnchorOptions()),
      corrections_(std::make_shared<KeyframeCorrections>()) {
  camera_.Validate("backend camera");
  WithPrefix("backend", [&] { options_.Validate(); });
  if (options_.threaded) thread_ = std::thread([this] { Loop(); });
}

Backend::~Backend() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    queue_.clear();
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool Backend::IsKeyframe(int frame, const SE3& pose) const {
  if (last_keyframe_frame_ < 0) return true;
  if (frame - last_keyframe_frame_ < options_.min_frames) return false;
  const SE3 motion = last_keyframe_pose_.Inverse() * pose;
  return motion.TranslationNorm() >= options_.min_translation_m ||
         motion.AngleDeg() >= options_.min_rotation_deg;
}

bool Backend::AddFrame(int frame, const SE3& world_from_cam, const ImageRgb8& rgb,
                       const DepthImage& depth, const SE3& depth_from_rgb,
                       const tracking::RollingShutter& rgb_shutter) {
  Require(!finished_, "backend: AddFrame after Finish");
  Require(depth_from_rgb.AllFinite(), "backend: frame ", frame, ": depth_from_rgb is not finite");
  Require(frame > last_frame_, "backend: frame ", frame, " after frame ", last_frame_);
  RethrowFailure();
  last_frame_ = frame;
  if (!IsKeyframe(frame, world_from_cam)) return false;
  last_keyframe_frame_ = frame;
  last_keyframe_pose_ = world_from_cam;
  Job job{frame, world_from_cam, rgb, depth, depth_from_rgb, rgb_shutter};
  if (!options_.threaded) {
    Process(std::move(job));
    return true;
  }
  {
    std::unique_lock<std::mutex> lock(mutex_);
    if (static_cast<int>(queue_.size()) >= options_.max_queue) {
      const Stopwatch wait;
      changed_.wait(lock, [&] {
        return static_cast<int>(queue_.size()) < options_.max_queue || failure_ != nullptr;
      });
      caller_wait_ms_ += wait.Ms();
    }
    queue_.push_back(std::move(job));
  }
  changed_.notify_all();
  RethrowFailure();
  return true;
}

void Backend::Loop() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopped and drained
      job = std::move(queue_.front());
      queue_.pop_front();
    }
    changed_.notify_all();
    try {
      Process(std::move(job));
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      failure_ = std::current_exception();
      queue_.clear();
      stop_ = true;
      changed_.notify_all();
      return;
    }
  }
}

void Backend::RethrowFailure() {
  std::exception_ptr f;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    f = failure_;
  }
  if (f) std::rethrow_exception(f);
}

void Backend::Finish() {
  if (finished_) {
    RethrowFailure();  // a failure stays reported
    return;
  }
  finished_ = true;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;  // the thread drains the queue before it stops
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
  stats_.caller_wait_ms = caller_wait_ms_;
  RethrowFailure();
}

void Backend::RequireFinished(const char* what) const {
  Require(finished_, "backend: ", what, " before Finish");
}

const BackendStatistics& Backend::Statistics() const {
  RequireFinished("Statistics");
  return stats_;
}

void Backend::Process(Job job) {
  auto kf = std::make_unique<Keyframe>();
  kf->frame = job.frame;
  kf->tracked = job.world_from_cam;
  const SE3& world_from_cam = job.world_from_cam;
  // Until it is optimised, a keyframe keeps the correction of the one before it.
  kf->optimised = keyframes_.empty() ? world_from_cam
                                     : keyframes_.back()->optimised *
                                           keyframes_.back()->tracked.Inverse() * world_from_cam;
  kf->features =
      extractor_.Extract(job.rgb, job.depth, camera_, job.depth_from_rgb, job.rgb_shutter);
  kf->rgb_from_cam = job.depth_from_rgb.Inverse();
  kf->landmark.assign(kf->features.size(), -1);
  if (options_.loop_closure && options_.loop_refine) {
    kf->cloud =
        tracking::PrepareDepthCloud(job.depth, nullptr, camera_, options_.loop_cloud, nullptr);
    // Every keyframe keeps its cloud for the whole run, and loop refinement's GICP reads only the
    // points, covariances and weights: the normals and the export's scales and rotations would
    // nearly double what each holds. (Swapped out: clear() would keep their capacity.)
    std::vector<tracking::Vec3f>().swap(kf->cloud.normals);
    std::vector<tracking::Vec3f>().swap(kf->cloud.scales);
    std::vector<Eigen::Quaternionf>().swap(kf->cloud.rotations);
  }
  keyframes_.push_back(std::move(kf));
  ++stats_.keyframes;
  Connect(keyframes_.size() - 1);
  bool moved = false;
  if (options_.loop_closure && DetectLoop(keyframes_.size() - 1)) {
    OptimisePoseGraph();
    moved = true;
  }
  if (options_.window_ba && keyframes_.size() >= 2) {
    OptimiseWindow();
    moved = true;
  }
  PublishCorrections(moved);
}

void Backend::PublishCorrections(bool moved) {
  auto c = std::make_shared<KeyframeCorrections>();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    c->version = corrections_->version + (moved ? 1 : 0);
  }
  for (const auto& kf : keyframes_) {
    c->frames.push_back(kf->frame);
    c->tracked.push_back(kf->tracked);
    c->optimised.push_back(kf->optimised);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  corrections_ = std::move(c);
}

std::shared_ptr<const KeyframeCorrections> Backend::Corrections() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return corrections_;
}

SE3 KeyframeCorrections::Corrected(int frame, const SE3& tracked_world_from_cam) const {
  const auto it = std::upper_bound(frames.begin(), frames.end(), frame);
  if (it == frames.begin()) return tracked_world_from_cam;
  const size_t k = static_cast<size_t>(std::prev(it) - frames.begin());
  return optimised[k] * tracked[k].Inverse() * tracked_world_from_cam;
}

bool Backend::DetectLoop(size_t k) {
  const Keyframe& cur = *keyframes_[k];
  if (k < static_cast<size_t>(options_.loop_min_gap)) return false;
  // Candidates by pose: the nearest old keyframes that look the same way.
  std::vector<std::pair<double, size_t>> near;
  for (size_t j = 0; j + static_cast<size_t>(options_.loop_min_gap) <= k; ++j) {
    const SE3 rel = keyframes_[j]->optimised.Inverse() * cur.optimised;
    if (rel.Within(options_.loop_radius_m, options_.loop_max_angle_deg))
      near.emplace_back(rel.TranslationNorm(), j);
  }
  std::sort(near.begin(), near.end());
  if (near.size() > static_cast<size_t>(options_.loop_candidates))
    near.resize(static_cast<size_t>(options_.loop_candidates));
  bool found = false;
  for (const auto& [distance, j] : near) {
    const Keyframe& old = *keyframes_[j];
    ++stats_.loop_candidates;
    const std::vector<tracking::FeatureMatch> matches =
        tracking::MatchFeatures(cur.features, old.features, options_.match_ratio, true);
    if (static_cast<int>(matches.size()) < options_.loop_min_inliers) continue;
    std::vector<Vec3> a, b;  // in each keyframe's camera
    for (const auto& m : matches) {
      a.push_back(cur.features.points[static_cast<size_t>(m.query)].cast<double>());
      b.push_back(old.features.points[static_cast<size_t>(m.train)].cast<double>());
    }
    const tracking::RansacResult r =
        tracking::RansacRigid(a, b, options_.ransac_threshold, options_.ransac_iterations,
                              static_cast<uint64_t>(cur.frame) * 977 + j);
    if (!r.ok || static_cast<int>(r.inliers.size()) < options_.loop_min_inliers) continue;
    SE3 old_from_cur = r.b_from_a;
    std::optional<tracking::GicpResult> refined;
    if (options_.loop_refine) {
      refined = RefineLoop(old, cur, r.b_from_a);
      if (!refined) {
        ++stats_.loops_unrefined;
        continue;
      }
      old_from_cur = refined->world_from_source;
    }
    // The measured relative pose against the current estimate of it.
    const SE3 estimate = old.optimised.Inverse() * cur.optimised;
    const SE3 change = estimate.Inverse() * old_from_cur;
    if (!change.Within(options_.loop_max_correction_m, options_.loop_max_correction_deg)) {
      ++stats_.loops_refused;
      continue;
    }
    loops_.push_back(LoopEdge{j, k, old_from_cur, LoopInformation(refined ? &*refined : nullptr)});
    const Eigen::Quaterniond q(old_from_cur.Rotation());
    log::Debug("backend: loop ", old.frame, " ", cur.frame, " ", old_from_cur.Translation().x(),
               " ", old_from_cur.Translation().y(), " ", old_from_cur.Translation().z(), " ", q.x(),
               " ", q.y(), " ", q.z(), " ", q.w(), " change ", change.TranslationNorm(), " m");
    ++stats_.loops;
    found = true;
  }
  return found;
}

std::optional<tracking::GicpResult> Backend::RefineLoop(const Keyframe& old, const Keyframe& cur,
                                                        const SE3& old_from_cur) const {
  if (old.cloud.size() == 0 || cur.cloud.size() == 0) return std::nullopt;
  tracking::GicpOptions go;
  go.motion_prior_ratio = 0;  // the start is RANSAC's, not a motion model's
  tracking::AlignOptions ao;
  ao.gates = go.Gates(false);
  const tracking::PreparedTarget target(tracking::CloudSnapshot(old.cloud), ao.gates);
  const tracking::GicpResult g =
      tracking::AlignGicp(cur.cloud, target, {}, old_from_cur, go, ao, nullptr);
  log::Debug("backend: loop refinement ", old.frame, " ", cur.frame, " weakest ",
             g.geo_weakest_ratio, " overlap ", g.inlier_ratio);
  if (!g.world_from_source.AllFinite() || g.inlier_ratio < options_.loop_refine_min_overlap ||
      g.correspondences < go.min_correspondences)
    return std::nullopt;
  if ((old_from_cur.Inverse() * g.world_from_source).TranslationNorm() > options_.loop_refine_max_m)
    return std::nullopt;
  return g;
}

Mat6 Backend::LoopInformation(const tracking::GicpResult* refined) const {
  Mat6 fixed = Mat6::Zero();
  fixed.diagonal() << Vec3::Constant(1 / options_.loop_sigma_rad),
      Vec3::Constant(1 / options_.loop_sigma_m);
  if (!refined || !options_.loop_hessian_information) return fixed;
  // GICP's Hessian is over a left perturbation of old_from_cur (old's frame); the loop factor's
  // error is a right one (cur's frame): delta = Ad(Z) eps.
  const Mat6 ad = refined->world_from_source.Adjoint();
  const Mat6 h = ad.transpose() * refined->hessian * ad;
  const double best =
      Eigen::SelfAdjointEigenSolver<Mat3>(h.bottomRightCorner<3, 3>(), Eigen::EigenvaluesOnly)
          .eigenvalues()(2);
  if (!(best > 0) || !h.allFinite()) return fixed;
  // A floor far below the fixed sigmas keeps it positive definite.
  Mat6 info = h / (best * options_.loop_sigma_m * options_.loop_sigma_m);
  info.diagonal() += 1e-4 * fixed.diagonal().cwiseAbs2();
  const Eigen::LLT<Mat6> llt(info);
  if (llt.info() != Eigen::Success) return fixed;
  return llt.matrixU();
}

BaRelativePose Backend::Odometry(size_t a, size_t b, int ia, int ib) const {
  // The front end drifts with the motion: the noise grows with the relative pose (floors at 0.1 m
  // and 0.1 rad).
  const SE3 z = keyframes_[a]->tracked.Inverse() * keyframes_[b]->tracked;
  const double sr = options_.odometry_sigma_rad * std::max(1.0, z.AngleRad() / 0.1);
  const double st = options_.odometry_sigma_m * std::max(1.0, z.TranslationNorm() / 0.1);
  Mat6 s = Mat6::Zero();
  s.diagonal() << 1 / sr, 1 / sr, 1 / sr, 1 / st, 1 / st, 1 / st;
  return BaRelativePose{ia, ib, z, s};
}

void Backend::OptimisePoseGraph() {
  // All keyframes, odometry between consecutive ones and every loop; the first holds the gauge.
  BaProblem p;
  p.camera = camera_;
  for (const auto& kf : keyframes_) p.poses.push_back(kf->optimised);
  p.fixed.assign(keyframes_.size(), false);
  p.fixed[0] = true;
  for (size_t k = 0; k + 1 < keyframes_.size(); ++k)
    p.relative_poses.push_back(Odometry(k, k + 1, static_cast<int>(k), static_cast<int>(k + 1)));
  for (const LoopEdge& l : loops_)
    p.relative_poses.push_back(
        {static_cast<int>(l.i), static_cast<int>(l.j), l.i_from_j, l.sqrt_information});
  const BaResult r = SolveBundleAdjustment(p, options_.ba);
  stats_.pose_graph_ms.push_back(r.seconds * 1e3);
  // Landmarks move with the keyframe that created them.
  std::vector<SE3> correction(keyframes_.size());
  for (size_t k = 0; k < keyframes_.size(); ++k) {
    correction[k] = r.poses[k] * keyframes_[k]->optimised.Inverse();
    keyframes_[k]->optimised = r.poses[k];
  }
  for (size_t l = 0; l < landmarks_.size(); ++l)
    landmarks_[l] = correction[landmark_owner_[l]] * landmarks_[l];
}

void Backend::Connect(size_t k) {
  Keyframe& cur = *keyframes_[k];
  const size_t first = k > static_cast<size_t>(options_.match_keyframes)
                           ? k - static_cast<size_t>(options_.match_keyframes)
                           : 0;
  for (size_t j = k; j-- > first;) {
    Keyframe& old = *keyframes_[j];
    const std::vector<tracking::FeatureMatch> matches =
        tracking::MatchFeatures(cur.features, old.features, options_.match_ratio, true);
    std::vector<Vec3> a, b;
    for (const auto& m : matches) {
      a.push_back(cur.features.points[static_cast<size_t>(m.query)].cast<double>());
      b.push_back(old.optimised * old.features.points[static_cast<size_t>(m.train)].cast<double>());
    }
    if (static_cast<int>(a.size()) < options_.min_inliers) {
      ++stats_.rejected_pairs;
      continue;
    }
    const tracking::RansacResult r =
        tracking::RansacRigid(a, b, options_.ransac_threshold, options_.ransac_iterations,
                              static_cast<uint64_t>(cur.frame) * 131 + j);
    if (!r.ok || static_cast<int>(r.inliers.size()) < options_.min_inliers) {
      ++stats_.rejected_pairs;
      continue;
    }
    ++stats_.verified_pairs;
    for (int i : r.inliers) {
      const auto& m = matches[static_cast<size_t>(i)];
      int& lq = cur.landmark[static_cast<size_t>(m.query)];
      int& lt = old.landmark[static_cast<size_t>(m.train)];
      if (lq >= 0) continue;  // already tied to a landmark through a newer keyframe
      if (lt < 0) {
        lt = static_cast<int>(landmarks_.size());
        landmarks_.push_back(b[static_cast<size_t>(i)]);
        landmark_owner_.push_back(j);
        ++stats_.landmarks;
        ++stats_.observations;
      }
      lq = lt;
      ++stats_.observations;
    }
  }
}

void Backend::OptimiseWindow() {
  const size_t n = keyframes_.size();
  if (n < 2) return;
  const size_t start = n > static_cast<size_t>(options_.window) ? n - options_.window : 0;
  // The window's landmarks, and every keyframe that sees one (older ones held fixed).
  std::map<int, int> landmark_index;  // global -> problem
  for (int l : WindowLandmarks(start)) landmark_index.emplace(l, 0);
  BaProblem p;
  p.camera = camera_;
  for (auto& [global, local] : landmark_index) {
    local = static_cast<int>(p.landmarks.size());
    p.landmarks.push_back(landmarks_[static_cast<size_t>(global)]);
  }
  std::vector<size_t> keyframe_of;  // problem keyframe -> backend keyframe
  for (size_t k = 0; k < n; ++k) {
    const Keyframe& kf = *keyframes_[k];
    const bool in_window = k >= start;
    std::vector<BaObservation> obs;
    for (size_t f = 0; f < kf.landmark.size(); ++f) {
      const auto it = landmark_index.find(kf.landmark[f]);
      if (kf.landmark[f] < 0 || it == landmark_index.end()) continue;
      BaObservation o;
      o.keyframe = static_cast<int>(keyframe_of.size());
      o.landmark = it->second;
      o.pixel = kf.features.pixels[f].cast<double>();
      if (f < kf.features.scales.size()) o.pixel_scale = kf.features.scales[f];
      o.rgb_from_cam = kf.rgb_from_cam;
      o.range = kf.features.points[f].cast<double>().norm();
      obs.push_back(o);
    }
    // The keyframe just before the window stays in it (fixed) for its odometry to the window.
    if (!in_window && obs.empty() && k + 1 != start) continue;
    keyframe_of.push_back(k);
    p.poses.push_back(kf.optimised);
    // The first keyframe holds the gauge; so do the older ones outside the window.
    p.fixed.push_back(!in_window || k == 0);
    p.observations.insert(p.observations.end(), obs.begin(), obs.end());
  }
  // Odometry into and between the window's keyframes, as the front end tracked them.
  for (size_t i = 0; i + 1 < keyframe_of.size(); ++i) {
    const size_t a = keyframe_of[i], b = keyframe_of[i + 1];
    if (b < start || b != a + 1) continue;
    p.relative_poses.push_back(Odometry(a, b, static_cast<int>(i), static_cast<int>(i + 1)));
  }
  // Without an older fixed keyframe the window's first holds the gauge.
  if (std::none_of(p.fixed.begin(), p.fixed.end(), [](bool f) { return f; })) p.fixed[0] = true;
  BaOptions bo = options_.ba;
  bo.max_iterations = options_.window_iterations;
  const BaResult r = SolveBundleAdjustment(p, bo);
  log::Debug("backend: window ", keyframe_of.size(), " keyframes ", p.landmarks.size(),
             " landmarks ", p.observations.size(), " observations ", r.iterations, " iterations ",
             r.seconds * 1e3, " ms");
  ++stats_.solves;
  stats_.solve_ms.push_back(r.seconds * 1e3);
  stats_.solve_landmarks.push_back(static_cast<int>(p.landmarks.size()));
  for (size_t i = 0; i < keyframe_of.size(); ++i)
    if (!p.fixed[i]) keyframes_[keyframe_of[i]]->optimised = r.poses[i];
  for (const auto& [global, local] : landmark_index)
    landmarks_[static_cast<size_t>(global)] = r.landmarks[static_cast<size_t>(local)];
}

std::vector<int> Backend::WindowLandmarks(size_t start) const {
  const size_t n = keyframes_.size();
  std::unordered_map<int, int> track;  // landmark -> observations in all keyframes
  for (size_t k = start; k < n; ++k)
    for (int l : keyframes_[k]->landmark)
      if (l >= 0) track.emplace(l, 0);
  const size_t cap = static_cast<size_t>(options_.window_max_landmarks);
  std::vector<int> out;
  if (track.size() <= cap) {
    for (const auto& [l, count] : track) out.push_back(l);
    return out;
  }
  for (const auto& kf : keyframes_)
    for (int l : kf->landmark)
      if (const auto it = track.find(l); l >= 0 && it != track.end()) ++it->second;
  // Each window keyframe offers its landmarks, longest tracks first (newest on a tie); they take
  // turns so that every keyframe keeps its share.
  std::vector<std::vector<int>> offers;
  for (size_t k = start; k < n; ++k) {
    std::vector<int> own;
    for (int l : keyframes_[k]->landmark)
      if (l >= 0) own.push_back(l);
    std::sort(own.begin(), own.end(), [&](int a, int b) {
      const int ta = track.at(a), tb = track.at(b);
      return ta != tb ? ta > tb : a > b;
    });
    offers.push_back(std::move(own));
  }
  std::unordered_set<int> taken;
  for (size_t turn = 0; out.size() < cap; ++turn) {
    bool any = false;
    for (const auto& own : offers) {
      if (turn >= own.size()) continue;
      any = true;
      if (taken.insert(own[turn]).second) out.push_back(own[turn]);
      if (out.size() == cap) break;
    }
    if (!any) break;
  }
  return out;
}

SE3 Backend::Corrected(int frame, const SE3& tracked) const {
  RequireFinished("Corrected");
  return Corrections()->Corrected(frame, tracked);
}

std::vector<int> Backend::KeyframeFrames() const {
  RequireFinished("KeyframeFrames");
  std::vector<int> out;
  for (const auto& k : keyframes_) out.push_back(k->frame);
  return out;
}

std::vector<SE3> Backend::KeyframePoses() const {
  RequireFinished("KeyframePoses");
  std::vector<SE3> out;
  for (const auto& k : keyframes_) out.push_back(k->optimised);
  return out;
}

}  // namespace nsl::backend
