#pragma once
// Trajectories in TUM format: one row per pose, "timestamp tx ty tz qx qy qz qw" (world_from_cam),
// '#' comments, fields separated by spaces, tabs or commas (as TUM's tools accept).
// The on-disk quaternion order is x y z w; in memory it is Eigen's (see core/se3.h).

#include <string>

#include "nslslam/core/trajectory.h"

namespace nsl::io {

// Throws nsl::Error naming the file and line for a missing file, a row without 8 numbers, a
// non-finite value or a zero quaternion. Rows are returned sorted by time. A repeated timestamp
// keeps the later row in file order, as TUM's evaluation tools read it, and logs a warning.
Trajectory ReadTumTrajectory(const std::string& path);
// Writes with full precision; throws nsl::Error if the file cannot be written.
void WriteTumTrajectory(const std::string& path, const Trajectory& trajectory,
                        const std::string& header_comment = "");

// Splits a TUM-style text line into fields (spaces, tabs, commas); empty for blank/comment lines.
std::vector<std::string> SplitTumLine(const std::string& line);
// Parses a number in full; throws nsl::Error "<where>: <what> is not a number: '<text>'".
double ParseNumber(const std::string& text, const std::string& where, const std::string& what);

}  // namespace nsl::io
