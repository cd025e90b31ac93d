#include "nslslam/io/trajectory_io.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <system_error>

#include "nslslam/core/error.h"
#include "nslslam/core/log.h"
#include "nslslam/io/atomic_file.h"

namespace nsl::io {

std::vector<std::string> SplitTumLine(const std::string& line) {
  std::vector<std::string> fields;
  size_t first = line.find_first_not_of(" \t\r");
  if (first == std::string::npos || line[first] == '#') return fields;
  std::string cur;
  for (char c : line) {
    if (c == ' ' || c == '\t' || c == ',' || c == '\r' || c == '\n') {
      if (!cur.empty()) fields.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) fields.push_back(cur);
  return fields;
}

double ParseNumber(const std::string& text, const std::string& where, const std::string& what) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  if (end == begin || *end != '\0' || errno == ERANGE) {
    Fail(where, ": ", what, " is not a number: '", text, "'");
  }
  return v;
}

Trajectory ReadTumTrajectory(const std::string& path) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot open trajectory file");
  Trajectory traj;
  std::string line;
  int line_no = 0;
  static const char* kNames[8] = {"timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"};
  while (std::getline(in, line)) {
    ++line_no;
    const auto fields = SplitTumLine(line);
    if (fields.empty()) continue;
    const std::string where = Str(path, ":", line_no);
    Require(fields.size() == 8, where, ": expected 8 fields 'timestamp tx ty tz qx qy qz qw', got ",
            fields.size());
    double v[8];
    for (int i = 0; i < 8; ++i) {
      v[i] = ParseNumber(fields[i], where, kNames[i]);
      Require(std::isfinite(v[i]), where, ": ", kNames[i], " is not finite");
    }
    const Quat q(v[7], v[4], v[5], v[6]);  // disk x y z w -> Eigen (w, x, y, z)
    const double norm = q.norm();
    Require(norm > 1e-6, where, ": quaternion has zero norm");
    // Components near 1e154 overflow the norm, and normalising by it would give a zero rotation.
    Require(std::isfinite(norm), where, ": quaternion norm is not finite (components too large)");
    traj.push_back({v[0], SE3(q, Vec3(v[1], v[2], v[3]))});
  }
  Require(!in.bad(), path, ": read error");
  std::stable_sort(traj.begin(), traj.end(), [](const StampedPose& a, const StampedPose& b) {
    return a.timestamp < b.timestamp;
  });
  // A repeated timestamp keeps its later row, as TUM's associate.py / evaluate_ate.py read a
  // file into a dict (TUM's own fr2/desk groundtruth.txt repeats 1311868229.5760).
  Trajectory unique;
  unique.reserve(traj.size());
  int repeated = 0;
  double first_repeated = 0;
  for (const StampedPose& p : traj) {
    if (!unique.empty() && unique.back().timestamp == p.timestamp) {
      if (repeated++ == 0) first_repeated = p.timestamp;
      unique.back() = p;  // stable sort: p came later in the file
    } else {
      unique.push_back(p);
    }
  }
  if (repeated > 0)
    log::Warn(path, ": ", repeated, " repeated timestamp(s), the first ", std::setprecision(17),
              first_repeated, "; the later row of each is kept, as TUM's tools read it");
  return unique;
}

void WriteTumTrajectory(const std::string& path, const Trajectory& trajectory,
                        const std::string& header_comment) {
  AtomicFile file(path);
  std::ostringstream out;
  if (!header_comment.empty()) out << "# " << header_comment << "\n";
  out << "# timestamp tx ty tz qx qy qz qw\n";
  out << std::setprecision(9);
  for (const auto& p : trajectory) {
    const Quat& q = p.world_from_cam.Quaternion();
    const Vec3& t = p.world_from_cam.Translation();
    out << std::fixed << std::setprecision(6) << p.timestamp << std::defaultfloat
        << std::setprecision(10) << ' ' << t.x() << ' ' << t.y() << ' ' << t.z() << ' ' << q.x()
        << ' ' << q.y() << ' ' << q.z() << ' ' << q.w() << '\n';
  }
  file.Write(out.str());
  file.Commit();
}

std::vector<double> ReadTimestampFile(const std::string& path, int expected_count) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot open timestamp file");
  std::vector<double> stamps;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto fields = SplitTumLine(line);
    if (fields.empty()) continue;
    const std::string where = Str(path, ":", line_no);
    Require(fields.size() == 1, where, ": expected one timestamp per line, got ", fields.size(),
            " fields");
    const double t = ParseNumber(fields[0], where, "timestamp");
    Require(std::isfinite(t), where, ": timestamp is not finite");
    // Frames are stored in time order, so a timestamp at or before the previous one means the
    // file belongs to another sequence or was edited by hand.
    Require(stamps.empty() || t > stamps.back(), where, ": timestamp ", std::setprecision(17), t,
            " is not after the previous one (", stamps.empty() ? 0.0 : stamps.back(),
            "); timestamps must increase strictly");
    Require(expected_count < 0 || static_cast<int>(stamps.size()) < expected_count, where,
            ": more than ", expected_count, " timestamps (one per frame)");
    stamps.push_back(t);
  }
  Require(!in.bad(), path, ": read error");
  Require(expected_count < 0 || static_cast<int>(stamps.size()) == expected_count, path, ": ",
          stamps.size(), " timestamps for ", expected_count, " frames (one per frame)");
  return stamps;
}

void WriteTimestampFile(const std::string& path, const std::vector<double>& timestamps,
                        const std::string& header_comment) {
  AtomicFile file(path);
  std::ostringstream out;
  if (!header_comment.empty()) out << "# " << header_comment << "\n";
  out << "# timestamp (s), one line per frame\n";
  char buf[64];
  for (const double t : timestamps) {
    // Shortest round-trip form: TUM's 1305031102.175304 stays as it is, and reads back exactly.
    const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), t);
    Require(r.ec == std::errc(), path, ": cannot format timestamp ", t);
    out.write(buf, r.ptr - buf);
    out << '\n';
  }
  file.Write(out.str());
  file.Commit();
}

}  // namespace nsl::io
