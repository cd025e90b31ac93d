#include "nslslam/io/sequence.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <sstream>

#include "nslslam/core/depth_warp.h"
#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/io/atomic_file.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/trajectory_io.h"

namespace fs = std::filesystem;

namespace nsl::io {
namespace {

constexpr const char* kFormatSl = "nslslam-sl";
constexpr const char* kFormatTum = "tum-rgbd";
constexpr const char* kFormatReplica = "replica";
constexpr const char* kFormat7Scenes = "7scenes";
constexpr const char* kFormatRealSense = "realsense";

bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}
bool IsDir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

// The frame files of a per-frame folder must be exactly the n that sequence.yaml declares: one
// more would be silently ignored.
void RequireNoExtraFrames(const fs::path& dir, int n, const std::string& yaml) {
  int count = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string stem = e.path().stem().string();
    if (e.path().extension() == ".png" && !stem.empty() &&
        std::all_of(stem.begin(), stem.end(), [](char c) { return c >= '0' && c <= '9'; }))
      ++count;
  }
  Require(count == n, dir.string(), ": ", count, " frame files, but ", yaml, " declares ", n,
          " (num_frames)");
}

std::string FrameName(int i, const char* ext = ".png") {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06d%s", i, ext);
  return buf;
}

// ---- own format: YAML helpers that name the field on error --------------------------------------

YAML::Node Child(const YAML::Node& node, const std::string& key, const std::string& where) {
  Require(node.IsMap(), where, ": expected a map");
  const YAML::Node c = node[key];
  Require(c.IsDefined() && !c.IsNull(), where, ": missing field '", key, "'");
  return c;
}

double GetDouble(const YAML::Node& node, const std::string& key, const std::string& where) {
  const YAML::Node c = Child(node, key, where);
  Require(c.IsScalar(), where, ": field '", key, "' must be a number");
  return ParseNumber(c.Scalar(), where, key);
}

int GetInt(const YAML::Node& node, const std::string& key, const std::string& where) {
  const double v = GetDouble(node, key, where);
  Require(std::isfinite(v) && v == std::floor(v) && std::abs(v) < 1e9, where, ": field '", key,
          "' must be an integer, got ", v);
  return static_cast<int>(v);
}

std::string GetString(const YAML::Node& node, const std::string& key, const std::string& where) {
  const YAML::Node c = Child(node, key, where);
  Require(c.IsScalar(), where, ": field '", key, "' must be a string");
  return c.Scalar();
}

PinholeCamera GetCamera(const YAML::Node& node, const std::string& key, const std::string& where) {
  const YAML::Node c = Child(node, key, where);
  const std::string w = where + ": " + key;
  PinholeCamera cam(GetDouble(c, "fx", w), GetDouble(c, "fy", w), GetDouble(c, "cx", w),
                    GetDouble(c, "cy", w), GetInt(c, "width", w), GetInt(c, "height", w));
  cam.Validate(where + ": " + key);
  return cam;
}

SE3 GetTransform(const YAML::Node& node, const std::string& key, const std::string& where) {
  const YAML::Node c = Child(node, key, where);
  Require(c.IsSequence() && c.size() == 16, where, ": field '", key,
          "' must be a list of 16 numbers (row-major 4x4)");
  Mat4 m;
  for (int i = 0; i < 16; ++i) {
    Require(c[i].IsScalar(), where, ": ", key, "[", i, "] must be a number");
    m(i / 4, i % 4) = ParseNumber(c[i].Scalar(), where, Str(key, "[", i, "]"));
  }
  try {
    return SE3::FromMatrix(m);
  } catch (const Error& e) {
    Fail(where, ": ", key, ": ", e.what());
  }
}

void EmitCamera(YAML::Emitter& out, const char* key, const PinholeCamera& c) {
  out << YAML::Key << key << YAML::Value << YAML::Flow << YAML::BeginMap;
  out << YAML::Key << "width" << YAML::Value << c.width;
  out << YAML::Key << "height" << YAML::Value << c.height;
  out << YAML::Key << "fx" << YAML::Value << c.fx;
  out << YAML::Key << "fy" << YAML::Value << c.fy;
  out << YAML::Key << "cx" << YAML::Value << c.cx;
  out << YAML::Key << "cy" << YAML::Value << c.cy;
  out << YAML::EndMap;
}

void EmitTransform(YAML::Emitter& out, const char* key, const SE3& T) {
  const Mat4 m = T.Matrix();
  out << YAML::Key << key << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (int i = 0; i < 16; ++i) out << m(i / 4, i % 4);
  out << YAML::EndSeq;
}

const char* PartDir(FramePart p) {
  switch (p) {
    case kIrLeft:
      return "ir_left";
    case kIrRight:
      return "ir_right";
    case kRgb:
      return "rgb";
    case kDepthGt:
      return "depth_gt";
    case kSensorDepth:
      return "sensor_depth";
    default:
      return "";
  }
}

constexpr FramePart kParts[] = {kIrLeft, kIrRight, kRgb, kDepthGt, kSensorDepth};

// ---- TUM RGB-D ---------------------------------------------------------------------------------

struct StampedFile {
  double t;
  std::string file;
};

std::vector<StampedFile> ReadTumList(const fs::path& path) {
  std::ifstream in(path);
  Require(in.good(), path.string(), ": cannot open");
  std::vector<StampedFile> rows;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto f = SplitTumLine(line);
    if (f.empty()) continue;
    const std::string where = Str(path.string(), ":", line_no);
    Require(f.size() >= 2, where, ": expected 'timestamp filename'");
    const double t = ParseNumber(f[0], where, "timestamp");
    Require(std::isfinite(t), where, ": timestamp is not finite");
    rows.push_back({t, f[1]});
  }
  std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.t < b.t; });
  return rows;
}

// Numbers separated by spaces or commas ("525 525 319.5 239.5"), as given in `field`.
std::vector<double> ParseNumberList(std::string text, const std::string& field) {
  std::replace(text.begin(), text.end(), ',', ' ');
  std::vector<double> out;
  for (const std::string& f : SplitTumLine(text)) {
    const double v = ParseNumber(f, field, "value");
    Require(std::isfinite(v), field, ": '", f, "' is not a finite number");
    out.push_back(v);
  }
  return out;
}

// "fx fy cx cy" for a camera of the given size.
PinholeCamera ParseIntrinsics(const std::string& text, const std::string& field, int width,
                              int height) {
  const std::vector<double> k = ParseNumberList(text, field);
  Require(k.size() == 4, field, ": expected 'fx fy cx cy', got ", k.size(), " numbers");
  PinholeCamera cam(k[0], k[1], k[2], k[3], width, height);
  cam.Validate(field);
  return cam;
}

// "tx ty tz" or "tx ty tz rx ry rz" (metres, axis-angle radians).
SE3 ParseTranslationRotation(const std::string& text, const std::string& field) {
  const std::vector<double> v = ParseNumberList(text, field);
  Require(v.size() == 3 || v.size() == 6, field, ": expected 'tx ty tz [rx ry rz]', got ", v.size(),
          " numbers");
  const Vec3 t(v[0], v[1], v[2]);
  const Vec3 r = v.size() == 6 ? Vec3(v[3], v[4], v[5]) : Vec3::Zero();
  return SE3(so3::Exp(r), t);
}

enum class TumPreset { kFr1, kFr2, kFr3, kRos };

PinholeCamera TumPresetCamera(TumPreset p) {
  // Intrinsics published with the TUM RGB-D benchmark (depth registered to colour, 640x480).
  switch (p) {
    case TumPreset::kFr1:
      return PinholeCamera(517.3, 516.5, 318.6, 255.3, 640, 480);
    case TumPreset::kFr2:
      return PinholeCamera(520.9, 521.0, 325.1, 249.7, 640, 480);
    case TumPreset::kFr3:
      return PinholeCamera(535.4, 539.2, 320.1, 247.6, 640, 480);
    case TumPreset::kRos:
      break;
  }
  return PinholeCamera(525.0, 525.0, 319.5, 239.5, 640, 480);
}

std::optional<TumPreset> ParseTumPreset(const std::string& which) {
  if (which == "fr1") return TumPreset::kFr1;
  if (which == "fr2") return TumPreset::kFr2;
  if (which == "fr3") return TumPreset::kFr3;
  if (which == "ros") return TumPreset::kRos;
  return std::nullopt;
}

// The camera named by sequence.tum_camera, or by the folder name when it is "auto".
PinholeCamera TumCamera(const std::string& which, const std::string& dir_name) {
  if (which != "auto") {
    const auto p = ParseTumPreset(which);
    Require(p.has_value(), "sequence.tum_camera must be auto, fr1, fr2, fr3 or ros, got '", which,
            "'");
    return TumPresetCamera(*p);
  }
  if (dir_name.find("freiburg1") != std::string::npos) return TumPresetCamera(TumPreset::kFr1);
  if (dir_name.find("freiburg2") != std::string::npos) return TumPresetCamera(TumPreset::kFr2);
  if (dir_name.find("freiburg3") != std::string::npos) return TumPresetCamera(TumPreset::kFr3);
  // Another camera in the TUM layout (a RealSense recording) would be tracked with wrong
  // intrinsics without a word: say that they are a guess.
  log::Warn(dir_name, ": no freiburg1/2/3 in the folder name and no calibration.yaml, so the ",
            "intrinsics are a guess (TUM's ROS default, fx = fy = 525, 640x480); give ",
            "sequence.intrinsics, sequence.calibration or sequence.tum_camera");
  return TumPresetCamera(TumPreset::kRos);
}

// An ORB-SLAM-style camera file (OpenCV FileStorage YAML, as ORB-SLAM2/3 ship for TUM and
// RealSense): Camera.fx/fy/cx/cy (ORB-SLAM3: Camera1.*), optional Camera.width/height and
// DepthMapFactor (depth PNG units per metre).
struct Calibration {
  PinholeCamera camera;
  std::optional<double> depth_scale;
};

// OpenCV's parse errors carry "(line): what" where the function name would be; the line counts
// from the text FileStorage was given, `header_lines` more than the file's.
std::string ParseError(const cv::Exception& e, int header_lines) {
  std::string what = e.func;
  const size_t close = what.find("): ");
  if (what.size() > 1 && what[0] == '(' && close != std::string::npos) {
    try {
      const int line = std::stoi(what.substr(1, close - 1)) - header_lines;
      what = Str("line ", line, ": ", what.substr(close + 3));
    } catch (const std::exception&) {
      // not a line number: keep OpenCV's text
    }
  } else {
    what = e.err;
  }
  std::replace(what.begin(), what.end(), '\n', ' ');
  return what;
}

// A YAML file for cv::FileStorage. OpenCV 4's FileStorage refuses a YAML file without its
// "%YAML:1.0" first line; plain YAML is given one, in memory (which also keeps OpenCV from logging
// about files on its own).
cv::FileStorage OpenYaml(const std::string& path) {
  Require(IsFile(path), path, ": no such calibration file");
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  Require(!in.bad(), path, ": cannot read");
  const int header_lines = text.rfind("%YAML", 0) == 0 ? 0 : 1;
  if (header_lines > 0) text = "%YAML:1.0\n" + text;
  cv::FileStorage storage;
  try {
    storage.open(text,
                 cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    Fail(path, ": cannot parse as YAML (", ParseError(e, header_lines), ")");
  }
  Require(storage.isOpened(), path, ": cannot parse as YAML");
  return storage;
}

// `field` of `node` as a number, nullopt when absent; `name` is its full name for messages.
std::optional<double> OptionalNumber(const cv::FileNode& node, const char* field,
                                     const std::string& path, const std::string& name) {
  const cv::FileNode n = node[field];
  if (n.empty()) return std::nullopt;
  Require(n.isReal() || n.isInt(), path, ": field '", name, "' must be a number");
  const double v = n.real();
  Require(std::isfinite(v), path, ": field '", name, "' is not finite");
  return v;
}

double RequiredNumber(const cv::FileNode& node, const char* field, const std::string& path,
                      const std::string& name) {
  const std::optional<double> v = OptionalNumber(node, field, path, name);
  Require(v.has_value(), path, ": missing field '", name, "'");
  return *v;
}

Calibration ReadCalibration(const std::string& path, int image_width, int image_height) {
  cv::FileStorage storage = OpenYaml(path);
  const cv::FileNode root = storage.root();
  // The first of `keys` present (ORB-SLAM3 names the camera Camera1).
  auto number = [&](std::initializer_list<const char*> keys) -> std::optional<double> {
    for (const char* k : keys)
      if (const std::optional<double> v = OptionalNumber(root, k, path, k)) return v;
    return std::nullopt;
  };
  auto required = [&](const char* key, const char* key3) {
    const auto v = number({key, key3});
    Require(v.has_value(), path, ": missing field '", key, "'");
    return *v;
  };
  Calibration c;
  const double fx = required("Camera.fx", "Camera1.fx"), fy = required("Camera.fy", "Camera1.fy");
  const double cx = required("Camera.cx", "Camera1.cx"), cy = required("Camera.cy", "Camera1.cy");
  const int w = static_cast<int>(number({"Camera.width"}).value_or(image_width));
  const int h = static_cast<int>(number({"Camera.height"}).value_or(image_height));
  c.camera = PinholeCamera(fx, fy, cx, cy, w, h);
  c.camera.Validate(path);
  c.depth_scale = number({"DepthMapFactor"});
  if (c.depth_scale) {
    Require(*c.depth_scale > 0, path, ": field 'DepthMapFactor' must be positive");
  }
  return c;
}

// Width and height of an image file (read once when a reader needs the camera's size).
ImageSize SizeOf(const std::string& path, bool depth = false) {
  if (depth) {
    const ImageU16 im = ReadGray16(path);
    return {im.width(), im.height()};
  }
  const ImageRgb8 im = ReadRgb8(path);
  return {im.width(), im.height()};
}

// Colour from another camera sampled at each depth pixel: back-project with the depth, move into
// the colour camera, project, interpolate bilinearly. Where the depth has a hole the frame's median
// depth stands in, so that the image stays continuous for feature detection (such pixels have no
// depth, so nothing is measured at them).
ImageRgb8 WarpRgbToDepth(const ImageRgb8& rgb, const PinholeCamera& rgb_cam,
                         const SE3& rgb_from_depth, const DepthImage& depth,
                         const PinholeCamera& depth_cam) {
  std::vector<float> valid;
  valid.reserve(depth.size() / 4);
  for (size_t i = 0; i < depth.size(); i += 7)
    if (depth.data()[i] > 0) valid.push_back(depth.data()[i]);
  float fill = 2.0f;
  if (!valid.empty()) {
    std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
    fill = valid[valid.size() / 2];
  }
  ImageRgb8 out(depth_cam.width, depth_cam.height, Rgb8{0, 0, 0});
  const Mat3 R = rgb_from_depth.Rotation();
  const Vec3 t = rgb_from_depth.Translation();
  for (int v = 0; v < depth_cam.height; ++v) {
    for (int u = 0; u < depth_cam.width; ++u) {
      const float z = depth(u, v) > 0 ? depth(u, v) : fill;
      const Vec3 p = R * depth_cam.Backproject(u, v, z) + t;
      if (p.z() <= 1e-6) continue;
      const Vec2 uv = rgb_cam.Project(p);
      const double x = uv.x(), y = uv.y();
      if (!(x >= 0 && y >= 0 && x <= rgb.width() - 1 && y <= rgb.height() - 1)) continue;
      const int x0 = std::min(static_cast<int>(x), rgb.width() - 2);
      const int y0 = std::min(static_cast<int>(y), rgb.height() - 2);
      const double ax = x - x0, ay = y - y0;
      auto mix = [&](uint8_t Rgb8::*c) {
        const double top = (1 - ax) * rgb(x0, y0).*c + ax * rgb(x0 + 1, y0).*c;
        const double bot = (1 - ax) * rgb(x0, y0 + 1).*c + ax * rgb(x0 + 1, y0 + 1).*c;
        return static_cast<uint8_t>(std::lround((1 - ay) * top + ay * bot));
      };
      out(u, v) = Rgb8{mix(&Rgb8::r), mix(&Rgb8::g), mix(&Rgb8::b)};
    }
  }
  return out;
}

// The parts every reader fills the same way.
Sequence NewSequence(const char* format, const fs::path& root, const SequenceOptions& options) {
  Sequence seq;
  seq.format = format;
  seq.root = fs::absolute(root).string();
  seq.gt_max_gap = options.gt_max_gap;
  return seq;
}

void ReadOptionalTrajectory(const fs::path& file, Trajectory* out) {
  if (IsFile(file)) *out = ReadTumTrajectory(file.string());
}

}  // namespace

void SequenceOptions::Validate() const {
  Require(std::isfinite(tum_max_dt) && tum_max_dt > 0, "tum_max_dt must be positive");
  Require(tum_camera == "auto" || ParseTumPreset(tum_camera).has_value(),
          "tum_camera must be auto, fr1, fr2, fr3 or ros, got '", tum_camera, "'");
  Require(std::isfinite(replica_fps) && replica_fps > 0, "replica_fps must be positive");
  Require(std::isfinite(gt_max_gap) && gt_max_gap > 0, "gt_max_gap must be positive");
  if (!intrinsics.empty()) ParseIntrinsics(intrinsics, "intrinsics", 640, 480);
  ParseIntrinsics(sevenscenes_rgb_camera, "sevenscenes_rgb_camera", 640, 480);
  ParseTranslationRotation(sevenscenes_rgb_from_depth, "sevenscenes_rgb_from_depth");
}

// ---- Sequence ----------------------------------------------------------------------------------

bool Sequence::has(FramePart part) const {
  if (frames.empty()) return false;
  const FrameFiles& f = frames.front();
  switch (part) {
    case kIrLeft:
      return !f.ir_left.empty();
    case kIrRight:
      return !f.ir_right.empty();
    case kRgb:
      return !f.rgb.empty();
    case kDepthGt:
      return !f.depth_gt.empty();
    case kSensorDepth:
      return !f.sensor_depth.empty();
    default:
      return false;
  }
}

std::optional<SE3> Sequence::GroundTruthPose(int i) const {
  Require(i >= 0 && i < size(), "frame index ", i, " out of range [0, ", size(), ")");
  if (groundtruth.empty()) return std::nullopt;
  const double t = frames[i].timestamp;
  auto it = std::lower_bound(groundtruth.begin(), groundtruth.end(), t,
                             [](const StampedPose& p, double v) { return p.timestamp < v; });
  constexpr double kExact = 1e-6;
  if (it != groundtruth.end() && std::abs(it->timestamp - t) < kExact) return it->world_from_cam;
  if (it != groundtruth.begin() && std::abs(std::prev(it)->timestamp - t) < kExact) {
    return std::prev(it)->world_from_cam;
  }
  if (it == groundtruth.end() || it == groundtruth.begin()) return std::nullopt;
  const StampedPose& a = *std::prev(it);
  const StampedPose& b = *it;
  if (b.timestamp - a.timestamp > gt_max_gap) return std::nullopt;
  const double s = (t - a.timestamp) / (b.timestamp - a.timestamp);
  return Interpolate(a.world_from_cam, b.world_from_cam, s);
}

Frame Sequence::Load(int i, unsigned parts) const {
  Require(i >= 0 && i < size(), root, ": frame index ", i, " out of range [0, ", size(), ")");
  const FrameFiles& f = frames[i];
  Frame fr;
  fr.index = i;
  fr.timestamp = f.timestamp;
  const ImageSize rgb_size{rig.rgb.width, rig.rgb.height};
  const ImageSize ir_size{rig.ir_left.width, rig.ir_left.height};
  if ((parts & kIrLeft) && !f.ir_left.empty()) fr.ir_left = ReadGray8(f.ir_left, ir_size);
  if ((parts & kIrRight) && !f.ir_right.empty()) {
    fr.ir_right = ReadGray8(f.ir_right, {rig.right.width, rig.right.height});
  }
  if ((parts & kDepthGt) && !f.depth_gt.empty()) {
    fr.depth_gt = ReadDepthPng(f.depth_gt, depth_gt_scale, rgb_size);
  }
  // Warping colour needs the depth it is registered with, even when depth was not asked for.
  const bool warp = (parts & kRgb) && !f.rgb.empty() && rgb_warp.has_value();
  if (((parts & kSensorDepth) || warp) && !f.sensor_depth.empty()) {
    if (sensor_depth_warp) {
      const PinholeCamera& cam = sensor_depth_warp->camera;
      const DepthImage raw = ReadDepthPng(f.sensor_depth, sensor_depth_scale,
                                          {cam.width, cam.height}, sensor_depth_missing);
      WarpDepth(raw, cam, sensor_depth_warp->rgb_from_depth, rig.rgb, &fr.sensor_depth);
    } else {
      fr.sensor_depth =
          ReadDepthPng(f.sensor_depth, sensor_depth_scale, rgb_size, sensor_depth_missing);
    }
  }
  if (warp) {
    const ImageRgb8 raw = ReadRgb8(f.rgb, {rgb_warp->camera.width, rgb_warp->camera.height});
    const DepthImage& z = fr.sensor_depth.empty() ? fr.depth_gt : fr.sensor_depth;
    fr.rgb = WarpRgbToDepth(raw, rgb_warp->camera, rgb_warp->rgb_from_depth, z, rig.rgb);
    if (!(parts & kSensorDepth)) fr.sensor_depth = DepthImage();
  } else if ((parts & kRgb) && !f.rgb.empty()) {
    fr.rgb = ReadRgb8(f.rgb, rgb_size);
  }
  return fr;
}

std::string DetectSequenceFormat(const std::string& dir) {
  const fs::path d(dir);
  if (IsFile(d / "sequence.yaml")) return kFormatSl;
  if (IsFile(d / "rgb.txt") && IsFile(d / "depth.txt")) return kFormatTum;
  if (IsFile(d / "frame-000000.depth.png") && IsFile(d / "frame-000000.pose.txt"))
    return kFormat7Scenes;
  if (IsDir(d / "results") && IsFile(d / "traj.txt")) return kFormatReplica;
  // Last: an own-format sequence also has ir_left/ (and ir_right/ in stereo mode), but its
  // sequence.yaml is recognised first; one whose writer has not finished has no sequence.yaml yet,
  // and its depth_gt/ or sensor_depth/ tell it from a recording (which has depth/).
  if (IsDir(d / "ir_left") && IsDir(d / "ir_right") && !IsDir(d / "depth_gt") &&
      !IsDir(d / "sensor_depth"))
    return kFormatRealSense;
  if (IsFile(d / "left.png")) return kFormatRealSense;
  return "";
}

Sequence OpenSequence(const std::string& dir, const SequenceOptions& options) {
  options.Validate();
  Require(IsDir(dir), dir, ": no such sequence directory");
  const std::string fmt = DetectSequenceFormat(dir);
  if (fmt == kFormatSl) return OpenSlSequence(dir, options);
  if (fmt == kFormatTum) return OpenTumRgbd(dir, options);
  if (fmt == kFormat7Scenes) return OpenSevenScenes(dir, options);
  if (fmt == kFormatReplica) return OpenReplica(dir, options);
  if (fmt == kFormatRealSense) return OpenRealSense(dir, options);
  Fail(dir,
       ": not a sequence (no sequence.yaml, no TUM rgb.txt + depth.txt, no 7-Scenes "
       "frame-000000.depth.png + .pose.txt, no Replica results/ + traj.txt, no RealSense "
       "ir_left/ + ir_right/ or left.png)");
}

// ---- own SL format -----------------------------------------------------------------------------

Sequence OpenSlSequence(const std::string& dir, const SequenceOptions& options) {
  const fs::path root(dir);
  const std::string yaml_path = (root / "sequence.yaml").string();
  YAML::Node doc;
  try {
    doc = YAML::LoadFile(yaml_path);
  } catch (const YAML::BadFile&) {
    Fail(yaml_path, ": cannot open");
  } catch (const YAML::Exception& e) {
    Fail(yaml_path, ":", e.mark.line + 1, ": invalid YAML: ", e.msg);
  }
  const std::string& w = yaml_path;
  Require(doc.IsMap(), w, ": expected a YAML map");
  Sequence seq = NewSequence(kFormatSl, root, options);
  try {
    const std::string fmt = GetString(doc, "format", w);
    Require(fmt == kFormatSl, w, ": field 'format' must be '", kFormatSl, "', got '", fmt, "'");
    const int version = GetInt(doc, "version", w);
    Require(version == 1, w, ": unsupported version ", version, " (this build reads version 1)");
    Rig& rig = seq.rig;
    const std::string mode = GetString(doc, "mode", w);
    rig.mode = ParseNameOrFail<SlMode>(mode, w + ": field 'mode'");
    rig.fps = GetDouble(doc, "fps", w);
    if (doc["rgb_rolling_shutter_ms"])
      rig.rgb_readout_ms = GetDouble(doc, "rgb_rolling_shutter_ms", w);
    rig.depth_scale = GetDouble(doc, "depth_scale", w);
    rig.rgb = GetCamera(doc, "rgb", w);
    rig.rgb_from_ir_left = SE3();
    if (rig.has_ir()) {
      rig.ir_left = GetCamera(doc, "ir_left", w);
      rig.rgb_from_ir_left = GetTransform(doc, "rgb_from_ir_left", w);
      if (rig.mode == SlMode::kProjector) {
        rig.right = GetCamera(doc, "projector", w);
        rig.left_from_right = GetTransform(doc, "ir_left_from_projector", w);
      } else {
        rig.right = GetCamera(doc, "ir_right", w);
        rig.left_from_right = GetTransform(doc, "ir_left_from_ir_right", w);
      }
      if (doc["baseline"]) {
        const double b = GetDouble(doc, "baseline", w);
        Require(std::abs(b - rig.baseline()) < 1e-6, w, ": field 'baseline' (", b,
                ") disagrees with the extrinsics (", rig.baseline(), ")");
      }
    }
    try {
      rig.Validate();
    } catch (const Error& e) {
      Fail(w, ": ", e.what());
    }
    seq.depth_gt_scale = seq.sensor_depth_scale = rig.depth_scale;
    const int n = GetInt(doc, "num_frames", w);
    Require(n >= 1, w, ": field 'num_frames' must be at least 1, got ", n);

    // Which per-frame folders exist; each must hold all n frames.
    unsigned parts = 0;
    for (FramePart p : kParts)
      if (IsDir(root / PartDir(p))) parts |= p;
    Require(parts & kRgb || parts & kIrLeft, w, ": neither rgb/ nor ir_left/ exists");
    if (rig.has_ir()) Require(parts & kIrLeft, w, ": mode ", mode, " needs ir_left/");
    if (rig.mode == SlMode::kStereo) Require(parts & kIrRight, w, ": stereo mode needs ir_right/");
    if (!(parts & kRgb))
      log::Warn(w, ": no rgb/, so the frames have no colour: no anchors, no backend keyframes and ",
                "an uncoloured reconstruction");
    // Optional per-frame timestamps (a sequence converted from TUM keeps the source's, so its
    // ground truth lines up with TUM's own); without the file frame i is at i / fps.
    const fs::path stamps_file = root / "timestamps.txt";
    std::vector<double> stamps;
    if (IsFile(stamps_file)) stamps = ReadTimestampFile(stamps_file.string(), n);
    // Grown frame by frame: a corrupt num_frames then fails on the first missing file instead of
    // allocating for all of them.
    for (int i = 0; i < n; ++i) {
      FrameFiles& f = seq.frames.emplace_back();
      f.timestamp = stamps.empty() ? i / rig.fps : stamps[i];
      for (FramePart p : kParts) {
        if (!(parts & p)) continue;
        const fs::path file = root / PartDir(p) / FrameName(i);
        Require(IsFile(file), file.string(), ": missing (sequence.yaml declares ", n, " frames)");
        std::string s = file.string();
        switch (p) {
          case kIrLeft:
            f.ir_left = s;
            break;
          case kIrRight:
            f.ir_right = s;
            break;
          case kRgb:
            f.rgb = s;
            break;
          case kDepthGt:
            f.depth_gt = s;
            break;
          case kSensorDepth:
            f.sensor_depth = s;
            break;
          default:
            break;
        }
      }
    }
    for (FramePart p : kParts)
      if (parts & p) RequireNoExtraFrames(root / PartDir(p), n, w);
    if (rig.mode == SlMode::kProjector) {
      std::string pattern = "pattern.png";
      if (doc["pattern"]) pattern = GetString(doc, "pattern", w);
      seq.pattern = ReadGray8((root / pattern).string(), {rig.right.width, rig.right.height});
    }
  } catch (const YAML::Exception& e) {
    Fail(w, ":", e.mark.line + 1, ": ", e.msg);
  }
  ReadOptionalTrajectory(root / "groundtruth.txt", &seq.groundtruth);
  ReadOptionalTrajectory(root / "reference.txt", &seq.reference);
  if (IsFile(root / "scene.ply")) seq.scene_mesh = fs::absolute(root / "scene.ply").string();
  return seq;
}

// ---- TUM RGB-D ---------------------------------------------------------------------------------

Sequence OpenTumRgbd(const std::string& dir, const SequenceOptions& options) {
  options.Validate();
  const fs::path root = fs::absolute(dir);
  Sequence seq = NewSequence(kFormatTum, root, options);
  seq.rig.mode = SlMode::kNone;
  seq.rig.depth_scale = 5000.0;
  seq.sensor_depth_scale = 5000.0;
  const auto rgb = ReadTumList(root / "rgb.txt");
  const auto depth = ReadTumList(root / "depth.txt");
  Require(!rgb.empty(), (root / "rgb.txt").string(), ": no entries");
  Require(!depth.empty(), (root / "depth.txt").string(), ": no entries");
  // Intrinsics, most specific first: sequence.intrinsics, a calibration file, tum_camera or the
  // folder name (a guess, with a warning, when nothing names the camera).
  std::string calibration = options.calibration;
  if (calibration.empty() && IsFile(root / "calibration.yaml"))
    calibration = (root / "calibration.yaml").string();
  if (!options.intrinsics.empty() || !calibration.empty()) {
    const ImageSize size = SizeOf((root / rgb.front().file).string());
    if (!calibration.empty()) {
      const Calibration c = ReadCalibration(calibration, size.width, size.height);
      seq.rig.rgb = c.camera;
      if (c.depth_scale) seq.rig.depth_scale = seq.sensor_depth_scale = *c.depth_scale;
    }
    if (!options.intrinsics.empty())
      seq.rig.rgb =
          ParseIntrinsics(options.intrinsics, "sequence.intrinsics", size.width, size.height);
  } else {
    seq.rig.rgb = TumCamera(options.tum_camera, root.filename().string());
  }
  // Greedy association by smallest time difference, as TUM's associate.py.
  struct Cand {
    double diff;
    size_t a, b;
  };
  std::vector<Cand> cands;
  size_t lo = 0;
  for (size_t a = 0; a < rgb.size(); ++a) {
    while (lo < depth.size() && depth[lo].t < rgb[a].t - options.tum_max_dt) ++lo;
    for (size_t b = lo; b < depth.size() && depth[b].t < rgb[a].t + options.tum_max_dt; ++b) {
      const double d = std::abs(rgb[a].t - depth[b].t);
      if (d < options.tum_max_dt) cands.push_back({d, a, b});
    }
  }
  std::stable_sort(cands.begin(), cands.end(),
                   [](const Cand& x, const Cand& y) { return x.diff < y.diff; });
  std::vector<bool> used_a(rgb.size()), used_b(depth.size());
  std::vector<std::pair<size_t, size_t>> pairs;
  for (const Cand& c : cands) {
    if (used_a[c.a] || used_b[c.b]) continue;
    used_a[c.a] = used_b[c.b] = true;
    pairs.emplace_back(c.a, c.b);
  }
  std::sort(pairs.begin(), pairs.end());
  Require(!pairs.empty(), seq.root, ": no rgb/depth pairs within ", options.tum_max_dt, " s");
  for (const auto& [a, b] : pairs) {
    FrameFiles f;
    f.timestamp = rgb[a].t;
    f.rgb = (root / rgb[a].file).string();
    f.sensor_depth = (root / depth[b].file).string();
    seq.frames.push_back(f);
  }
  // rgb.txt rates are ~30 Hz; estimate the frame rate from the timestamps.
  if (seq.frames.size() > 1) {
    const double span = seq.frames.back().timestamp - seq.frames.front().timestamp;
    if (span > 0) seq.rig.fps = (seq.frames.size() - 1) / span;
  }
  ReadOptionalTrajectory(root / "groundtruth.txt", &seq.groundtruth);
  return seq;
}

// ---- Microsoft 7-Scenes -------------------------------------------------------------------------

namespace {

std::string SevenScenesFile(const fs::path& root, int i, const char* suffix) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "frame-%06d.%s", i, suffix);
  return (root / buf).string();
}

// Every whitespace-separated number of a small text file (7-Scenes' matrices), in order.
std::vector<double> ReadNumbers(const std::string& path) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot open");
  std::vector<double> out;
  std::string w;
  while (in >> w) out.push_back(ParseNumber(w, path, Str("entry ", out.size())));
  return out;
}

// A pose file: a row-major 4x4 camera-to-world of the depth camera; nullopt when it holds
// non-finite values (the dataset's mark for a frame KinectFusion could not place).
std::optional<SE3> ReadSevenScenesPose(const std::string& path) {
  const std::vector<double> v = ReadNumbers(path);
  Require(v.size() == 16, path, ": expected 16 numbers (row-major 4x4), got ", v.size());
  Mat4 m;
  for (int k = 0; k < 16; ++k) m(k / 4, k % 4) = v[k];
  if (!m.allFinite()) return std::nullopt;
  // KinectFusion's rotations are orthonormal to about 1e-4 only (accumulated in float): accept
  // and orthonormalise what is close to a rotation, refuse what is not.
  const Mat3 R = m.topLeftCorner<3, 3>();
  const double off = (R * R.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff();
  Require(off < 1e-2 && R.determinant() > 0, path,
          ": the rotation block is not a rotation (|R R^T - I| = ", off, ")");
  Require((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() < 1e-6, path,
          ": the last row is not [0 0 0 1]");
  return SE3(so3::Orthonormalize(R), m.topRightCorner<3, 1>());
}

}  // namespace

Sequence OpenSevenScenes(const std::string& dir, const SequenceOptions& options) {
  options.Validate();
  const fs::path root = fs::absolute(dir);
  Sequence seq = NewSequence(kFormat7Scenes, root, options);
  seq.rig.mode = SlMode::kNone;
  // 30 Hz, no timestamps; depth in millimetres with 65535 for no depth.
  seq.rig.fps = 30.0;
  seq.rig.depth_scale = seq.sensor_depth_scale = 1000.0;
  seq.sensor_depth_missing = 65535;

  int n = 0;
  while (IsFile(SevenScenesFile(root, n, "depth.png"))) ++n;
  Require(n > 0, seq.root, ": no frame-000000.depth.png");
  const ImageSize size = SizeOf(SevenScenesFile(root, 0, "depth.png"), true);
  // The dataset's published depth intrinsics, also in camera-intrinsics.txt when it is there.
  seq.rig.rgb = PinholeCamera(585.0, 585.0, 320.0, 240.0, size.width, size.height);
  const fs::path k_file = root / "camera-intrinsics.txt";
  if (IsFile(k_file)) {
    const std::vector<double> k = ReadNumbers(k_file.string());
    Require(k.size() == 9, k_file.string(), ": expected a 3x3 matrix, got ", k.size(), " numbers");
    seq.rig.rgb = PinholeCamera(k[0], k[4], k[2], k[5], size.width, size.height);
    seq.rig.rgb.Validate(k_file.string());
  }
  if (!options.intrinsics.empty())
    seq.rig.rgb =
        ParseIntrinsics(options.intrinsics, "sequence.intrinsics", size.width, size.height);

  const char* colour_ext =
      IsFile(SevenScenesFile(root, 0, "color.png")) ? "color.png" : "color.jpg";
  const bool has_colour = IsFile(SevenScenesFile(root, 0, colour_ext));
  int unplaced = 0;
  for (int i = 0; i < n; ++i) {
    FrameFiles f;
    f.timestamp = i / seq.rig.fps;
    f.sensor_depth = SevenScenesFile(root, i, "depth.png");
    if (has_colour && options.sevenscenes_rgb != RgbRegistration::kDrop) {
      f.rgb = SevenScenesFile(root, i, colour_ext);
      Require(IsFile(f.rgb), f.rgb, ": missing (frame-000000 has colour)");
    }
    const std::string pose = SevenScenesFile(root, i, "pose.txt");
    if (IsFile(pose)) {
      if (const auto T = ReadSevenScenesPose(pose))
        seq.groundtruth.push_back({f.timestamp, *T});
      else
        ++unplaced;
    }
    seq.frames.push_back(f);
  }
  if (unplaced > 0)
    log::Warn(seq.root, ": ", unplaced, " pose files hold non-finite values; those frames have ",
              "no ground truth");
  if (has_colour && options.sevenscenes_rgb == RgbRegistration::kWarp) {
    const ImageSize c = SizeOf(SevenScenesFile(root, 0, colour_ext));
    seq.rgb_warp = Sequence::Unregistered{
        ParseIntrinsics(options.sevenscenes_rgb_camera, "sequence.sevenscenes_rgb_camera", c.width,
                        c.height),
        ParseTranslationRotation(options.sevenscenes_rgb_from_depth,
                                 "sequence.sevenscenes_rgb_from_depth")};
  }
  if (has_colour && options.sevenscenes_rgb == RgbRegistration::kAsIs)
    log::Warn(seq.root, ": colour is used as if registered to depth (sequence.sevenscenes_rgb = ",
              "as_is); it comes from another camera");
  return seq;
}

// ---- Replica (NICE-SLAM release) ---------------------------------------------------------------

Sequence OpenReplica(const std::string& dir, const SequenceOptions& options) {
  options.Validate();
  const fs::path root = fs::absolute(dir);
  Sequence seq = NewSequence(kFormatReplica, root, options);
  seq.rig.mode = SlMode::kNone;
  seq.rig.fps = options.replica_fps;
  // NICE-SLAM's configs/Replica/replica.yaml; overridden by cam_params.json (in the sequence or
  // its parent, as the release ships it).
  PinholeCamera cam(600.0, 600.0, 599.5, 339.5, 1200, 680);
  double scale = 6553.5;
  for (const fs::path& p : {root / "cam_params.json", root.parent_path() / "cam_params.json"}) {
    if (!IsFile(p)) continue;
    std::ifstream in(p);
    nlohmann::json j;
    try {
      in >> j;
      const auto& c = j.at("camera");
      cam = PinholeCamera(c.at("fx").get<double>(), c.at("fy").get<double>(),
                          c.at("cx").get<double>(), c.at("cy").get<double>(), c.at("w").get<int>(),
                          c.at("h").get<int>());
      scale = c.at("scale").get<double>();
    } catch (const nlohmann::json::exception& e) {
      Fail(p.string(), ": ", e.what());
    }
    cam.Validate(p.string() + ": camera");
    Require(scale > 0, p.string(), ": camera.scale must be positive");
    break;
  }
  seq.rig.rgb = cam;
  if (!options.intrinsics.empty())
    seq.rig.rgb = ParseIntrinsics(options.intrinsics, "sequence.intrinsics", cam.width, cam.height);
  seq.rig.depth_scale = scale;
  seq.depth_gt_scale = scale;

  const fs::path traj_path = root / "traj.txt";
  std::ifstream in(traj_path);
  Require(in.good(), traj_path.string(), ": cannot open");
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto f = SplitTumLine(line);
    if (f.empty()) continue;
    const std::string where = Str(traj_path.string(), ":", line_no);
    Require(f.size() == 16, where, ": expected 16 numbers (row-major 4x4), got ", f.size());
    Mat4 m;
    for (int k = 0; k < 16; ++k) m(k / 4, k % 4) = ParseNumber(f[k], where, Str("entry ", k));
    SE3 T;
    try {
      T = SE3::FromMatrix(m);
    } catch (const Error& e) {
      Fail(where, ": ", e.what());
    }
    const int i = static_cast<int>(seq.groundtruth.size());
    seq.groundtruth.push_back({i / options.replica_fps, T});
  }
  const int n = static_cast<int>(seq.groundtruth.size());
  Require(n > 0, traj_path.string(), ": no poses");
  for (int i = 0; i < n; ++i) {
    char rgb[64], depth[64];
    std::snprintf(rgb, sizeof(rgb), "frame%06d.jpg", i);
    std::snprintf(depth, sizeof(depth), "depth%06d.png", i);
    FrameFiles f;
    f.timestamp = i / options.replica_fps;
    f.rgb = (root / "results" / rgb).string();
    f.depth_gt = (root / "results" / depth).string();
    Require(IsFile(f.rgb), f.rgb, ": missing (traj.txt has ", n, " poses)");
    Require(IsFile(f.depth_gt), f.depth_gt, ": missing (traj.txt has ", n, " poses)");
    seq.frames.push_back(f);
  }
  const fs::path mesh = root.parent_path() / (root.filename().string() + "_mesh.ply");
  if (IsFile(mesh)) seq.scene_mesh = mesh.string();
  return seq;
}

// ---- RealSense recordings ----------------------------------------------------------------------

namespace {

// A RealSense calibration (docs/sequence_format.md), read with cv::FileStorage so that a file with
// OpenCV's %YAML:1.0 header reads as well as plain YAML. Unknown fields are refused: a misspelt
// optional one (depth_scal) would otherwise leave its default in place without a word.
struct RealSenseCalibration {
  PinholeCamera ir_left, ir_right;
  double baseline = 0.0;
  double depth_scale = 1000.0;
  double fps = 30.0;
  std::optional<PinholeCamera> rgb;
  SE3 rgb_from_ir_left;
};

void RefuseUnknownFields(const cv::FileNode& map, std::initializer_list<const char*> known,
                         const std::string& path, const std::string& prefix) {
  std::string list;
  for (const char* k : known) list += list.empty() ? k : Str(", ", k);
  for (cv::FileNodeIterator it = map.begin(); it != map.end(); ++it) {
    const std::string name = (*it).name();
    bool ok = false;
    for (const char* k : known) ok = ok || name == k;
    Require(ok, path, ": unknown field '", prefix, name, "' (known: ", list, ")");
  }
}

// {width, height, fx, fy, cx, cy}, and cx_right when `cx_right` is given (the IR pair).
PinholeCamera CalibrationCamera(const cv::FileNode& root, const char* key, const std::string& path,
                                std::optional<double>* cx_right = nullptr) {
  const cv::FileNode c = root[key];
  Require(!c.empty(), path, ": missing field '", key, "' (a map {width, height, fx, fy, cx, cy})");
  Require(c.isMap(), path, ": field '", key, "' must be a map {width, height, fx, fy, cx, cy}");
  const std::string k = key;
  if (cx_right != nullptr) {
    RefuseUnknownFields(c, {"width", "height", "fx", "fy", "cx", "cy", "cx_right"}, path, k + ".");
    *cx_right = OptionalNumber(c, "cx_right", path, k + ".cx_right");
  } else {
    RefuseUnknownFields(c, {"width", "height", "fx", "fy", "cx", "cy"}, path, k + ".");
  }
  auto size = [&](const char* f) {
    const double v = RequiredNumber(c, f, path, k + "." + f);
    Require(v == std::floor(v) && v >= 1 && v <= 65536, path, ": field '", k, ".", f,
            "' must be a whole number of pixels in [1, 65536], got ", v);
    return static_cast<int>(v);
  };
  const int w = size("width"), h = size("height");
  PinholeCamera cam(
      RequiredNumber(c, "fx", path, k + ".fx"), RequiredNumber(c, "fy", path, k + ".fy"),
      RequiredNumber(c, "cx", path, k + ".cx"), RequiredNumber(c, "cy", path, k + ".cy"), w, h);
  cam.Validate(path + ": " + k);
  return cam;
}

RealSenseCalibration ReadRealSenseCalibration(const std::string& path) {
  cv::FileStorage storage = OpenYaml(path);
  const cv::FileNode root = storage.root();
  Require(root.isMap(), path, ": expected a YAML map (ir, baseline, ...)");
  RefuseUnknownFields(root, {"ir", "baseline", "depth_scale", "fps", "rgb", "rgb_from_ir_left"},
                      path, "");
  RealSenseCalibration c;
  std::optional<double> cx_right;
  c.ir_left = CalibrationCamera(root, "ir", path, &cx_right);
  c.ir_right = c.ir_left;
  if (cx_right) c.ir_right.cx = *cx_right;
  c.baseline = RequiredNumber(root, "baseline", path, "baseline");
  Require(c.baseline > 0, path, ": field 'baseline' must be positive (metres), got ", c.baseline);
  // The D4xx baselines are 50-95 mm: a value in millimetres would scale every depth by 1000.
  Require(c.baseline < 1.0, path, ": field 'baseline' is ", c.baseline,
          " m; it is in metres (a RealSense D435 has 0.05)");
  c.depth_scale = OptionalNumber(root, "depth_scale", path, "depth_scale").value_or(1000.0);
  Require(c.depth_scale > 0, path, ": field 'depth_scale' must be positive (units per metre), got ",
          c.depth_scale);
  c.fps = OptionalNumber(root, "fps", path, "fps").value_or(30.0);
  Require(c.fps > 0, path, ": field 'fps' must be positive, got ", c.fps);
  const bool has_rgb = !root["rgb"].empty(), has_extrinsic = !root["rgb_from_ir_left"].empty();
  Require(has_rgb == has_extrinsic, path, ": field '", has_rgb ? "rgb_from_ir_left" : "rgb",
          "' is missing (a colour camera needs both 'rgb' and 'rgb_from_ir_left')");
  if (has_rgb) {
    c.rgb = CalibrationCamera(root, "rgb", path);
    const cv::FileNode t = root["rgb_from_ir_left"];
    Require(t.isSeq() && t.size() == 16, path,
            ": field 'rgb_from_ir_left' must be a list of 16 numbers (row-major 4x4)");
    Mat4 m;
    for (int i = 0; i < 16; ++i) {
      const cv::FileNode e = t[i];
      Require(e.isReal() || e.isInt(), path, ": field 'rgb_from_ir_left[", i,
              "]' must be a number");
      m(i / 4, i % 4) = e.real();
    }
    try {
      c.rgb_from_ir_left = SE3::FromMatrix(m);
    } catch (const Error& e) {
      Fail(path, ": field 'rgb_from_ir_left': ", e.what());
    }
  }
  return c;
}

}  // namespace

Sequence OpenRealSense(const std::string& dir, const SequenceOptions& options) {
  options.Validate();
  const fs::path root = fs::absolute(dir);
  Sequence seq = NewSequence(kFormatRealSense, root, options);
  // The frames first: a folder that is no recording is named as such before its calibration.
  const bool multi = IsDir(root / "ir_left");
  bool has_rgb = false;
  std::vector<double> stamps;  // from timestamps.txt; empty = frame i at i / fps
  if (multi) {
    const fs::path left = root / "ir_left";
    int n = 0;
    while (IsFile(left / FrameName(n))) ++n;
    Require(n > 0, (left / FrameName(0)).string(), ": missing (ir_left/ holds the frames from ",
            FrameName(0), ")");
    // A gap would silently end the recording early: every image in ir_left/ must be counted.
    int images = 0;
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(left, ec))
      images += e.path().extension() == ".png" ? 1 : 0;
    Require(images == n, (left / FrameName(n)).string(), ": missing (ir_left/ holds ", images,
            " images; frames are numbered from 000000 without gaps)");
    const bool has_depth = IsDir(root / "depth");
    has_rgb = IsDir(root / "rgb");
    Require(IsDir(root / "ir_right"), (root / "ir_right").string(),
            ": missing (a stereo recording needs ir_right/ beside ir_left/)");
    const fs::path stamps_file = root / "timestamps.txt";
    if (IsFile(stamps_file)) stamps = ReadTimestampFile(stamps_file.string(), n);
    for (int i = 0; i < n; ++i) {
      FrameFiles f;
      auto need = [&](const char* folder) {
        const fs::path p = root / folder / FrameName(i);
        Require(IsFile(p), p.string(), ": missing (ir_left/ holds ", n, " frames)");
        return p.string();
      };
      f.ir_left = (left / FrameName(i)).string();
      f.ir_right = need("ir_right");
      if (has_depth) f.sensor_depth = need("depth");
      if (has_rgb) f.rgb = need("rgb");
      seq.frames.push_back(f);
    }
  } else {
    FrameFiles f;
    f.ir_left = (root / "left.png").string();
    f.ir_right = (root / "right.png").string();
    Require(IsFile(f.ir_left), seq.root, ": not a RealSense recording (no ir_left/, no left.png)");
    Require(IsFile(f.ir_right), f.ir_right, ": missing (left.png needs its stereo partner)");
    if (IsFile(root / "camera_depth_mm.png"))
      f.sensor_depth = (root / "camera_depth_mm.png").string();
    seq.frames.push_back(f);
  }

  std::string calibration = options.calibration;
  if (calibration.empty()) {
    calibration = (root / "calibration.yaml").string();
    Require(IsFile(calibration), seq.root,
            ": a RealSense recording needs its calibration: give sequence.calibration=<file> or "
            "put calibration.yaml in the folder (docs/sequence_format.md)");
  }
  const RealSenseCalibration c = ReadRealSenseCalibration(calibration);
  Rig& rig = seq.rig;
  rig.mode = SlMode::kStereo;
  rig.ir_left = c.ir_left;
  rig.right = c.ir_right;
  rig.left_from_right = SE3::Trans(c.baseline, 0, 0);
  rig.depth_scale = seq.sensor_depth_scale = c.depth_scale;
  rig.fps = c.fps;
  if (has_rgb) {
    Require(c.rgb.has_value(), calibration, ": missing field 'rgb' (the recording has rgb/; ",
            "give the colour camera and rgb_from_ir_left)");
    rig.rgb = *c.rgb;
    rig.rgb_from_ir_left = c.rgb_from_ir_left;
    // The camera's depth is in IR-left; the sequence's depth maps are in the RGB camera.
    seq.sensor_depth_warp = Sequence::Unregistered{c.ir_left, c.rgb_from_ir_left};
  } else {
    // No colour: IR-left is the RGB frame (depth maps and trajectories are in it).
    rig.rgb = rig.ir_left;
    rig.rgb_from_ir_left = SE3();
  }
  try {
    rig.Validate();
  } catch (const Error& e) {
    Fail(calibration, ": ", e.what());
  }
  for (size_t i = 0; i < seq.frames.size(); ++i)
    seq.frames[i].timestamp = stamps.empty() ? static_cast<double>(i) / rig.fps : stamps[i];
  // The calibration comes from elsewhere: a size that does not match it is the likeliest mistake,
  // so check it here (Load checks every image against the cameras too).
  const FrameFiles& f0 = seq.frames.front();
  const ImageSize ir = SizeOf(f0.ir_left);
  Require(ir.width == rig.ir_left.width && ir.height == rig.ir_left.height, f0.ir_left,
          ": image is ", ir.width, "x", ir.height, " but ", calibration, " gives ir ",
          rig.ir_left.width, "x", rig.ir_left.height);
  if (has_rgb) {
    const ImageSize rgb = SizeOf(f0.rgb);
    Require(rgb.width == rig.rgb.width && rgb.height == rig.rgb.height, f0.rgb, ": image is ",
            rgb.width, "x", rgb.height, " but ", calibration, " gives rgb ", rig.rgb.width, "x",
            rig.rgb.height);
  }
  return seq;
}

// ---- writer ------------------------------------------------------------------------------------

SlSequenceWriter::SlSequenceWriter(std::string dir, Rig rig, double depth_scale)
    : dir_(std::move(dir)), rig_(std::move(rig)), depth_scale_(depth_scale) {
  rig_.depth_scale = depth_scale_;
  rig_.Validate();
  std::error_code ec;
  if (IsDir(dir_) && !fs::is_empty(dir_, ec)) {
    // Only an earlier sequence (or the remains of an interrupted write) may be replaced; never
    // delete anything else.
    const fs::path root(dir_);
    bool ours = IsFile(root / "sequence.yaml") || IsFile(root / "sequence.yaml.tmp");
    for (FramePart p : kParts) ours = ours || IsDir(root / PartDir(p));
    Require(ours, dir_, ": directory exists and is not an nslslam sequence; refusing to overwrite");
    for (FramePart p : kParts) fs::remove_all(root / PartDir(p), ec);
    RemoveOutputs(dir_, [](const std::string& name) {
      for (const char* f : {"sequence.yaml", "sequence.yaml.tmp", "groundtruth.txt",
                            "reference.txt", "timestamps.txt", "pattern.png", "scene.ply"})
        if (name == f) return true;
      return false;
    });
  }
  fs::create_directories(dir_, ec);
  Require(!ec && IsDir(dir_), dir_, ": cannot create directory (", ec.message(), ")");
  fs::remove(fs::path(dir_) / "sequence.yaml", ec);
  Require(!IsFile(fs::path(dir_) / "sequence.yaml"), dir_, ": cannot remove old sequence.yaml");
}

void SlSequenceWriter::WritePattern(const ImageU8& pattern) {
  Require(rig_.mode == SlMode::kProjector, dir_, ": a pattern belongs to projector mode only");
  Require(pattern.SameSize(rig_.right.width, rig_.right.height), dir_, ": pattern is ",
          pattern.width(), "x", pattern.height(), ", projector is ", rig_.right.width, "x",
          rig_.right.height);
  WriteGray8((fs::path(dir_) / "pattern.png").string(), pattern);
  has_pattern_ = true;
}

void SlSequenceWriter::WriteFrame(const Frame& frame) {
  for (const auto& job : WriteFrameJobs(frame)) job();
}

std::vector<std::function<void()>> SlSequenceWriter::WriteFrameJobs(const Frame& frame) {
  Require(frame.index == next_, dir_, ": frames must be written in order; expected ", next_,
          ", got ", frame.index);
  Require(std::isfinite(frame.timestamp), dir_, ": frame ", frame.index,
          " has a non-finite timestamp");
  Require(next_ == 0 || frame.timestamp > timestamps_.back(), dir_, ": frame ", frame.index,
          " has timestamp ", std::setprecision(17), frame.timestamp, ", not after frame ",
          next_ - 1, "'s ", next_ > 0 ? timestamps_.back() : 0.0,
          " (timestamps must increase strictly)");
  unsigned parts = 0;
  auto check = [&](bool present, FramePart p, int w, int h, int fw, int fh) {
    if (!present) return;
    Require(fw == w && fh == h, dir_, ": frame ", frame.index, " ", PartDir(p), " is ", fw, "x", fh,
            ", expected ", w, "x", h);
    parts |= p;
  };
  const Rig& r = rig_;
  check(!frame.ir_left.empty(), kIrLeft, r.ir_left.width, r.ir_left.height, frame.ir_left.width(),
        frame.ir_left.height());
  check(!frame.ir_right.empty(), kIrRight, r.right.width, r.right.height, frame.ir_right.width(),
        frame.ir_right.height());
  check(!frame.rgb.empty(), kRgb, r.rgb.width, r.rgb.height, frame.rgb.width(), frame.rgb.height());
  check(!frame.depth_gt.empty(), kDepthGt, r.rgb.width, r.rgb.height, frame.depth_gt.width(),
        frame.depth_gt.height());
  check(!frame.sensor_depth.empty(), kSensorDepth, r.rgb.width, r.rgb.height,
        frame.sensor_depth.width(), frame.sensor_depth.height());
  if (next_ == 0) {
    parts_ = parts;
    Require(parts_ != 0, dir_, ": frame 0 has no images");
  }
  Require(parts == parts_, dir_, ": frame ", frame.index,
          " does not have the same images as frame 0");
  const fs::path root(dir_);
  auto path = [&](FramePart p) {
    std::error_code ec;
    fs::create_directories(root / PartDir(p), ec);
    return (root / PartDir(p) / FrameName(frame.index)).string();
  };
  std::vector<std::function<void()>> jobs;
  const double scale = depth_scale_;
  if (parts & kIrLeft)
    jobs.push_back([&frame, p = path(kIrLeft)] { WriteGray8(p, frame.ir_left); });
  if (parts & kIrRight)
    jobs.push_back([&frame, p = path(kIrRight)] { WriteGray8(p, frame.ir_right); });
  if (parts & kRgb) jobs.push_back([&frame, p = path(kRgb)] { WriteRgb8(p, frame.rgb); });
  if (parts & kDepthGt)
    jobs.push_back(
        [&frame, p = path(kDepthGt), scale] { WriteDepthPng(p, frame.depth_gt, scale); });
  if (parts & kSensorDepth)
    jobs.push_back(
        [&frame, p = path(kSensorDepth), scale] { WriteDepthPng(p, frame.sensor_depth, scale); });
  timestamps_.push_back(frame.timestamp);
  ++next_;
  return jobs;
}

void SlSequenceWriter::Finish(const Trajectory& groundtruth, const Trajectory& reference) {
  Require(next_ > 0, dir_, ": no frames written");
  Require(rig_.mode != SlMode::kProjector || has_pattern_, dir_,
          ": projector mode needs WritePattern() before Finish()");
  const fs::path root(dir_);
  // timestamps.txt only where the frames are not at i / fps (what a reader assumes without it):
  // rendered sequences keep exactly the files they had, and the reader computes the same
  // i / fps from the fps written below, so nothing is lost.
  bool uniform = true;
  for (int i = 0; i < next_; ++i) uniform = uniform && timestamps_[i] == i / rig_.fps;
  if (!uniform) {
    WriteTimestampFile((root / "timestamps.txt").string(), timestamps_,
                       "nslslam sequence: per-frame timestamps, frame 0 first");
  }
  if (!groundtruth.empty()) {
    Require(static_cast<int>(groundtruth.size()) == next_, dir_, ": ground truth has ",
            groundtruth.size(), " poses for ", next_, " frames");
    // One row per frame at the frame's own timestamp, so groundtruth.txt and the frames agree
    // exactly; a pose stamped elsewhere belongs to another frame (the caller's bug).
    Trajectory rows = groundtruth;
    for (int i = 0; i < next_; ++i) {
      Require(std::abs(rows[i].timestamp - timestamps_[i]) <= 1e-6, dir_, ": ground-truth pose ", i,
              " is stamped ", std::setprecision(17), rows[i].timestamp, ", frame ", i, " ",
              timestamps_[i], " (groundtruth.txt has one row per frame, at its timestamp)");
      rows[i].timestamp = timestamps_[i];
    }
    WriteTumTrajectory((root / "groundtruth.txt").string(), rows, "world_from_rgb");
  }
  if (!reference.empty()) WriteTumTrajectory((root / "reference.txt").string(), reference);

  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "format" << YAML::Value << kFormatSl;
  out << YAML::Key << "version" << YAML::Value << 1;
  out << YAML::Key << "mode" << YAML::Value << ToName(rig_.mode);
  out << YAML::Key << "num_frames" << YAML::Value << next_;
  out << YAML::Key << "fps" << YAML::Value << rig_.fps;
  if (rig_.rgb_readout_ms > 0)
    out << YAML::Key << "rgb_rolling_shutter_ms" << YAML::Value << rig_.rgb_readout_ms;
  out << YAML::Key << "depth_scale" << YAML::Value << depth_scale_;
  EmitCamera(out, "rgb", rig_.rgb);
  if (rig_.has_ir()) {
    EmitCamera(out, "ir_left", rig_.ir_left);
    const bool proj = rig_.mode == SlMode::kProjector;
    EmitCamera(out, proj ? "projector" : "ir_right", rig_.right);
    EmitTransform(out, proj ? "ir_left_from_projector" : "ir_left_from_ir_right",
                  rig_.left_from_right);
    EmitTransform(out, "rgb_from_ir_left", rig_.rgb_from_ir_left);
    out << YAML::Key << "baseline" << YAML::Value << rig_.baseline();
    if (proj) out << YAML::Key << "pattern" << YAML::Value << "pattern.png";
  }
  out << YAML::EndMap;
  WriteFileAtomically(
      (root / "sequence.yaml").string(),
      Str("# nslslam structured-light sequence; see docs/sequence_format.md\n", out.c_str(), "\n"));
}

}  // namespace nsl::io
