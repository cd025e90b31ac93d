#pragma once
// Trajectories in TUM format: one row per pose, "timestamp tx ty tz qx qy qz qw" (world_from_cam),
// '#' comments, fields separated by spaces, tabs or commas (as TUM's tools accept).
// The on-disk quaternion order is x y z w; in memory it is Eigen's (see core/se3.h).

#include <string>
#include <vector>

#include "nslslam/core/trajectory.h"

namespace nsl::io {

// Throws nsl::Error naming the file and line for a missing file, a row without 8 numbers, a
// non-finite value or a zero quaternion. Rows are returned sorted by time. A repeated timestamp
// keeps the later row in file order, as TUM's evaluation tools read it, and logs a warning.
Trajectory ReadTumTrajectory(const std::string& path);
// Writes with full precision; throws nsl::Error if the file cannot be written.
void WriteTumTrajectory(const std::string& path, const Trajectory& trajectory,
                        const std::string& header_comment = "");

// Per-frame timestamps (a sequence's timestamps.txt): one number of seconds per line, frame i on
// the i-th line that is not blank or a '#' comment. Throws nsl::Error naming the file and line for
// a line without exactly one number, a non-finite value or a timestamp not above the one before,
// and, when expected_count >= 0, for more or fewer than expected_count timestamps.
std::vector<double> ReadTimestampFile(const std::string& path, int expected_count = -1);
// Writes each timestamp as the shortest decimal that reads back to the same double (so a
// round trip is exact); throws nsl::Error if the file cannot be written.
void WriteTimestampFile(const std::string& path, const std::vector<double>& timestamps,
                        const std::string& header_comment = "");

// Splits a TUM-style text line into fields (spaces, tabs, commas); empty for blank/comment lines.
std::vector<std::string> SplitTumLine(const std::string& line);
// Parses a number in full; throws nsl::Error "<where>: <what> is not a number: '<text>'".
double ParseNumber(const std::string& text, const std::string& where, const std::string& what);

}  // namespace nsl::io
