#pragma once
// PLY files (Stanford polygon format): point clouds, triangle meshes and 3D Gaussian Splatting
// clouds, plus a general reader for any PLY file.
//
// READING
// - Formats: "ascii 1.0", "binary_little_endian 1.0", "binary_big_endian 1.0".
// - Header keywords: ply, format, comment, obj_info, element NAME COUNT, property TYPE NAME,
//   property list COUNTTYPE ITEMTYPE NAME, end_header. LF and CRLF line endings are accepted.
// - Types: char/int8, uchar/uint8, short/int16, ushort/uint16, int/int32, uint/uint32,
//   float/float32, double/float64. List count types must be integer types.
// - Elements and properties a reader does not need are skipped, in every format.
// - ASCII bodies hold one element per line (blank lines are ignored); integer-typed ASCII values
//   must be integral and within their type's range.
// - Every malformed input throws nsl::Error with a one-line message naming the file (and the
//   line for ASCII, the element and its index where relevant). Declared element counts are
//   checked against the file size before anything is allocated.
//
// WRITING
// - Binary files are always binary_little_endian; every writer validates its input (matching
//   array sizes, finite positions, face indices in range) and throws nsl::Error naming the file.
// - ASCII output uses the shortest decimal form that reads back to the same float, so ASCII
//   round trips are exact too.

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "nslslam/core/mesh.h"

namespace nsl::io {

// ---------------------------------------------------------------------------------------------
// Data types

// Points with optional per-point normals and 8-bit RGB colours (each empty or points.size()).
struct PointCloud {
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> normals;
  std::vector<std::array<uint8_t, 3>> colors;
  size_t size() const { return points.size(); }
};

// A 3D Gaussian Splatting cloud in the RAW storage convention of the reference 3DGS
// implementation (Kerbl et al. 2023), i.e. exactly what its .ply files hold:
// - opacity_logits: opacity BEFORE the sigmoid (activated opacity = Sigmoid(logit));
// - log_scales:     per-axis scale as a natural log (activated scale = exp(log_scale));
// - rotations:      quaternion stored as (w, x, y, z) = (rot_0, rot_1, rot_2, rot_3), not
//                   necessarily normalised (3DGS normalises at render time);
// - f_dc:           SH degree-0 coefficients per colour channel (rgb = 0.5 + kShC0 * f_dc);
// - f_rest:         higher-order SH coefficients, sh_rest_per_channel (K) per colour channel, so
//                   3K floats per Gaussian, stored Gaussian after Gaussian in file order
//                   f_rest_0 .. f_rest_{3K-1}. Within one Gaussian the layout is channel-major,
//                   as 3DGS writes it: [R_1..R_K, G_1..G_K, B_1..B_K]. K = (degree+1)^2 - 1, i.e.
//                   0, 3, 8 or 15 for SH degree 0..3.
// - normals:        empty or size(); 3DGS writes zeros. WriteGaussians writes zeros when empty;
//                   ReadGaussians leaves it empty when the file has no nx/ny/nz or all are zero.
// Converting to activated values is the map module's job; see the helpers below.
struct GaussianCloud {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3f> f_dc;
  std::vector<float> opacity_logits;
  std::vector<Eigen::Vector3f> log_scales;
  std::vector<Eigen::Vector4f> rotations;  // (w, x, y, z)
  int sh_rest_per_channel = 0;             // K
  std::vector<float> f_rest;               // size() * 3 * K
  size_t size() const { return positions.size(); }
};

// SH band-0 constant, 1 / (2 sqrt(pi)).
inline constexpr double kShC0 = 0.28209479177387814;

// rgb = 0.5 + kShC0 * f_dc (per channel, in 0..1 for displayable colours; not clamped).
inline Eigen::Vector3f ShDcToRgb(const Eigen::Vector3f& f_dc) {
  return (f_dc.cast<double>() * kShC0 + Eigen::Vector3d::Constant(0.5)).cast<float>();
}
// f_dc = (rgb - 0.5) / kShC0, the inverse of ShDcToRgb.
inline Eigen::Vector3f RgbToShDc(const Eigen::Vector3f& rgb) {
  return ((rgb.cast<double>() - Eigen::Vector3d::Constant(0.5)) / kShC0).cast<float>();
}

// ---------------------------------------------------------------------------------------------
// Format-specific readers and writers

// Reads element "vertex": x, y, z required (must be finite); nx, ny, nz optional (finite);
// red, green, blue optional (uchar as is, float/double scaled from 0..1, ushort from 0..65535,
// other integers clamped to 0..255). Other elements and properties are skipped.
PointCloud ReadPointCloud(const std::string& path);
// Reads "vertex" as ReadPointCloud does plus element "face" with list property vertex_indices
// (or vertex_index). Polygons with more than 3 vertices are fan-triangulated (0,i,i+1); faces with
// fewer than 3 vertices or an index outside [0, vertex count) are errors naming the face.
TriangleMesh ReadTriangleMesh(const std::string& path);
// Reads element "vertex" with float-convertible properties x y z f_dc_0..2 opacity scale_0..2
// rot_0..3 (all required), nx ny nz (optional) and f_rest_0..f_rest_{M-1} (optional; M must be a
// multiple of 3 and the names contiguous). All values must be finite.
GaussianCloud ReadGaussians(const std::string& path);

// Writes element "vertex" (float x y z, [float nx ny nz], [uchar red green blue]).
void WritePointCloud(const std::string& path, const PointCloud& cloud, bool binary = true);
// As WritePointCloud plus element "face" with "property list uchar int vertex_indices".
void WriteTriangleMesh(const std::string& path, const TriangleMesh& mesh, bool binary = true);
// Binary little endian, every property "property float NAME", in the order 3DGS writes:
// x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0..f_rest_{3K-1} opacity scale_0 scale_1 scale_2
// rot_0 rot_1 rot_2 rot_3.
void WriteGaussians(const std::string& path, const GaussianCloud& gaussians);

// ---------------------------------------------------------------------------------------------
// General PLY access

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };
enum class PlyType { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

// Size in bytes of one value of the type.
size_t PlyTypeSize(PlyType type);
// Canonical header name of the type ("char", "uchar", ..., "float", "double").
const char* PlyTypeName(PlyType type);

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // scalar type, or the list item type
  bool is_list = false;
  PlyType count_type = PlyType::kUInt8;  // list count type (integer), lists only
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
  // Index of the property with that name, or -1.
  int Find(const std::string& property_name) const;
};

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<std::string> comments;
  std::vector<std::string> obj_info;
  std::vector<PlyElement> elements;
  uint64_t data_offset = 0;  // byte offset of the body (just after "end_header\n")
  int header_lines = 0;      // number of header lines including "ply" and "end_header"
  // Index of the element with that name, or -1.
  int Find(const std::string& element_name) const;
};

// Parses and validates the header only (including the element-count vs file-size check).
PlyHeader ReadPlyHeader(const std::string& path);

// All values of one property of one element, converted to double (exact for every PLY type).
struct PlyPropertyData {
  std::string name;
  bool is_list = false;
  std::vector<double> values;     // scalar: one per element; list: all items concatenated
  std::vector<uint64_t> offsets;  // list only: element i has values[offsets[i], offsets[i+1])
};

struct PlyElementData {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyPropertyData> properties;                              // header order
  const PlyPropertyData* Find(const std::string& property_name) const;  // nullptr if absent
};

struct PlyData {
  PlyHeader header;
  std::vector<PlyElementData> elements;                               // header order
  const PlyElementData* Find(const std::string& element_name) const;  // nullptr if absent
};

// Reads every element and property of any PLY file as doubles (8 bytes per value in memory; the
// format-specific readers above are leaner).
PlyData ReadPly(const std::string& path);

}  // namespace nsl::io
