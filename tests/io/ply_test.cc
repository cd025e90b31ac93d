#include "nslslam/io/ply.h"

#include "nslslam/core/gaussians.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "nslslam/core/error.h"
#include "test_util.h"

namespace nsl::io {
namespace {

namespace fs = std::filesystem;

bool HostLittle() {
  const uint16_t one = 1;
  unsigned char b = 0;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

uint32_t Bits(float v) {
  uint32_t u = 0;
  std::memcpy(&u, &v, 4);
  return u;
}

// Exact (bitwise) float comparison, so -0.0 vs 0.0 and the last ulp are checked too.
void ExpectSameBits(const Eigen::Vector3f& a, const Eigen::Vector3f& b, size_t i) {
  for (int k = 0; k < 3; ++k) EXPECT_EQ(Bits(a[k]), Bits(b[k])) << "index " << i << " axis " << k;
}

// Builds a PLY body value by value in any of the three formats.
class Body {
 public:
  explicit Body(PlyFormat format) : format_(format) {}
  Body& V(PlyType t, double v) {
    if (format_ == PlyFormat::kAscii) {
      if (!row_empty_) s_ += ' ';
      std::ostringstream os;
      os << std::setprecision(17) << v;
      s_ += os.str();
      row_empty_ = false;
      return *this;
    }
    unsigned char b[8];
    size_t n = 0;
    switch (t) {
      case PlyType::kInt8: {
        const auto x = static_cast<int8_t>(v);
        n = 1;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kUInt8: {
        const auto x = static_cast<uint8_t>(v);
        n = 1;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kInt16: {
        const auto x = static_cast<int16_t>(v);
        n = 2;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kUInt16: {
        const auto x = static_cast<uint16_t>(v);
        n = 2;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kInt32: {
        const auto x = static_cast<int32_t>(v);
        n = 4;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kUInt32: {
        const auto x = static_cast<uint32_t>(v);
        n = 4;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kFloat32: {
        const auto x = static_cast<float>(v);
        n = 4;
        std::memcpy(b, &x, n);
        break;
      }
      case PlyType::kFloat64: {
        n = 8;
        std::memcpy(b, &v, n);
        break;
      }
    }
    const bool big = format_ == PlyFormat::kBinaryBigEndian;
    if (big == HostLittle()) std::reverse(b, b + n);
    s_.append(reinterpret_cast<const char*>(b), n);
    return *this;
  }
  Body& F(double v) { return V(PlyType::kFloat32, v); }
  Body& Raw(const std::string& text) {
    s_ += text;
    return *this;
  }
  Body& End() {
    if (format_ == PlyFormat::kAscii) s_ += '\n';
    row_empty_ = true;
    return *this;
  }
  const std::string& str() const { return s_; }

 private:
  PlyFormat format_;
  std::string s_;
  bool row_empty_ = true;
};

const char* FormatName(PlyFormat f) {
  switch (f) {
    case PlyFormat::kAscii:
      return "ascii";
    case PlyFormat::kBinaryLittleEndian:
      return "binary_little_endian";
    case PlyFormat::kBinaryBigEndian:
      return "binary_big_endian";
  }
  return "";
}

const PlyFormat kAllFormats[] = {PlyFormat::kAscii, PlyFormat::kBinaryLittleEndian,
                                 PlyFormat::kBinaryBigEndian};

class PlyTest : public ::testing::Test {
 protected:
  std::string Path(const std::string& name) const { return tmp_ / name; }
  std::string Write(const std::string& name, const std::string& bytes) const {
    const std::string p = Path(name);
    std::ofstream out(p, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    return p;
  }
  static std::string ReadAll(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream os;
    os << in.rdbuf();
    return os.str();
  }

  test::TempDir tmp_;
  const fs::path dir_{tmp_.str()};
};

// Runs f, which must throw nsl::Error with a one-line message containing the path and `part`.
template <typename F>
void ExpectError(F&& f, const std::string& path, const std::string& part) {
  test::ExpectErrorContaining(std::forward<F>(f), {path, part});
}

PointCloud MakeCloud(size_t n, bool normals, bool colors) {
  PointCloud c;
  const float specials[] = {0.0f,
                            -0.0f,
                            0.1f,
                            -1.0f / 3.0f,
                            std::numeric_limits<float>::denorm_min(),
                            std::numeric_limits<float>::min(),
                            std::numeric_limits<float>::max(),
                            -std::numeric_limits<float>::max(),
                            123456.789f,
                            1e-30f};
  for (size_t i = 0; i < n; ++i) {
    const float a = specials[i % 10];
    const float b = static_cast<float>(i) * 0.731f - 5.0f;
    c.points.emplace_back(a, b, std::sin(static_cast<float>(i)));
    if (normals) c.normals.emplace_back(std::cos(b), -a, 1.0f / (1.0f + static_cast<float>(i)));
    if (colors) {
      c.colors.push_back({static_cast<uint8_t>(i * 37), static_cast<uint8_t>(255 - i),
                          static_cast<uint8_t>(i % 2 == 0 ? 0 : 255)});
    }
  }
  return c;
}

void ExpectSameCloud(const PointCloud& a, const PointCloud& b) {
  ASSERT_EQ(a.points.size(), b.points.size());
  ASSERT_EQ(a.normals.size(), b.normals.size());
  ASSERT_EQ(a.colors.size(), b.colors.size());
  for (size_t i = 0; i < a.points.size(); ++i) ExpectSameBits(a.points[i], b.points[i], i);
  for (size_t i = 0; i < a.normals.size(); ++i) ExpectSameBits(a.normals[i], b.normals[i], i);
  EXPECT_EQ(a.colors, b.colors);
}

// ---------------------------------------------------------------------------------------------
// Round trips

TEST_F(PlyTest, PointCloudRoundTripBinaryAndAscii) {
  for (bool binary : {true, false}) {
    for (int variant = 0; variant < 4; ++variant) {
      const PointCloud cloud = MakeCloud(57, variant & 1, variant & 2);
      const std::string p = Path(Str("cloud_", binary, "_", variant, ".ply"));
      WritePointCloud(p, cloud, binary);
      const PointCloud back = ReadPointCloud(p);
      SCOPED_TRACE(Str("binary=", binary, " variant=", variant));
      ExpectSameCloud(cloud, back);
      const PlyHeader h = ReadPlyHeader(p);
      EXPECT_EQ(h.format, binary ? PlyFormat::kBinaryLittleEndian : PlyFormat::kAscii);
    }
  }
}

TEST_F(PlyTest, EmptyPointCloudRoundTrip) {
  const std::string p = Path("empty.ply");
  WritePointCloud(p, PointCloud{});
  EXPECT_TRUE(ReadPointCloud(p).points.empty());
}

TEST_F(PlyTest, TriangleMeshRoundTripBinaryAndAscii) {
  TriangleMesh mesh;
  const PointCloud c = MakeCloud(20, true, true);
  mesh.vertices = c.points;
  mesh.normals = c.normals;
  mesh.colors = c.colors;
  for (int32_t i = 0; i + 2 < 20; ++i) mesh.faces.push_back({i, i + 1, (i * 7) % 20});
  for (bool binary : {true, false}) {
    const std::string p = Path(Str("mesh_", binary, ".ply"));
    WriteTriangleMesh(p, mesh, binary);
    const TriangleMesh back = ReadTriangleMesh(p);
    ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      ExpectSameBits(back.vertices[i], mesh.vertices[i], i);
      ExpectSameBits(back.normals[i], mesh.normals[i], i);
    }
    EXPECT_EQ(back.colors, mesh.colors);
    EXPECT_EQ(back.faces, mesh.faces);
    // A mesh file is also a point cloud (faces skipped).
    EXPECT_EQ(ReadPointCloud(p).points.size(), mesh.vertices.size());
  }
  // Without normals and colours.
  TriangleMesh bare;
  bare.vertices = mesh.vertices;
  bare.faces = mesh.faces;
  const std::string p = Path("bare.ply");
  WriteTriangleMesh(p, bare, false);
  const TriangleMesh back = ReadTriangleMesh(p);
  EXPECT_TRUE(back.normals.empty());
  EXPECT_TRUE(back.colors.empty());
  EXPECT_EQ(back.faces, bare.faces);
}

GaussianCloud MakeGaussians(size_t n, int k, bool normals) {
  GaussianCloud g;
  g.sh_rest_per_channel = k;
  for (size_t i = 0; i < n; ++i) {
    const float f = static_cast<float>(i);
    g.positions.emplace_back(f * 0.1f, -f, 1.0f / (f + 1.0f));
    if (normals) g.normals.emplace_back(0.0f, f == 0.0f ? 1.0f : 0.5f, -0.25f);
    g.f_dc.emplace_back(0.3f * f, -1.7f, 0.0123f);
    g.opacity_logits.push_back(f - 3.5f);
    g.log_scales.emplace_back(-4.0f - f, -3.0f, std::log(0.01f));
    g.rotations.emplace_back(1.0f, 0.1f * f, -0.2f, 0.3f);
    for (int j = 0; j < 3 * k; ++j) g.f_rest.push_back(0.01f * static_cast<float>(j) - f);
  }
  return g;
}

void ExpectSameGaussians(const GaussianCloud& a, const GaussianCloud& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.sh_rest_per_channel, b.sh_rest_per_channel);
  ASSERT_EQ(a.normals.size(), b.normals.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ExpectSameBits(a.positions[i], b.positions[i], i);
    ExpectSameBits(a.f_dc[i], b.f_dc[i], i);
    ExpectSameBits(a.log_scales[i], b.log_scales[i], i);
    EXPECT_EQ(Bits(a.opacity_logits[i]), Bits(b.opacity_logits[i]));
    for (int k = 0; k < 4; ++k) EXPECT_EQ(Bits(a.rotations[i][k]), Bits(b.rotations[i][k]));
    if (!a.normals.empty()) ExpectSameBits(a.normals[i], b.normals[i], i);
  }
  ASSERT_EQ(a.f_rest.size(), b.f_rest.size());
  for (size_t i = 0; i < a.f_rest.size(); ++i) EXPECT_EQ(Bits(a.f_rest[i]), Bits(b.f_rest[i]));
}

std::string ExpectedGaussianHeader(size_t n, int k) {
  std::string h = Str("ply\nformat binary_little_endian 1.0\nelement vertex ", n, "\n");
  for (const char* name : {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"}) {
    h += Str("property float ", name, "\n");
  }
  for (int j = 0; j < 3 * k; ++j) h += Str("property float f_rest_", j, "\n");
  for (const char* name :
       {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"}) {
    h += Str("property float ", name, "\n");
  }
  return h + "end_header\n";
}

TEST_F(PlyTest, GaussiansRoundTripAndExactLayout) {
  for (int k : {0, 3, 15}) {
    for (bool normals : {false, true}) {
      SCOPED_TRACE(Str("K=", k, " normals=", normals));
      const GaussianCloud g = MakeGaussians(11, k, normals);
      const std::string p = Path(Str("g_", k, "_", normals, ".ply"));
      WriteGaussians(p, g);
      ExpectSameGaussians(g, ReadGaussians(p));

      const std::string bytes = ReadAll(p);
      const std::string header = ExpectedGaussianHeader(11, k);
      ASSERT_GE(bytes.size(), header.size());
      EXPECT_EQ(bytes.substr(0, header.size()), header);
      const size_t floats_per = 17 + 3 * static_cast<size_t>(k);
      ASSERT_EQ(bytes.size(), header.size() + 11 * floats_per * 4);
      // Gaussian 2 as raw little-endian floats, in the 3DGS order.
      std::vector<float> row(floats_per);
      std::memcpy(row.data(), bytes.data() + header.size() + 2 * floats_per * 4, floats_per * 4);
      if (HostLittle()) {
        EXPECT_EQ(row[0], g.positions[2].x());
        EXPECT_EQ(row[3], normals ? g.normals[2].x() : 0.0f);
        EXPECT_EQ(row[6], g.f_dc[2].x());
        if (k > 0) {
          EXPECT_EQ(row[9], g.f_rest[2 * 3 * static_cast<size_t>(k)]);
        }
        EXPECT_EQ(row[9 + 3 * static_cast<size_t>(k)], g.opacity_logits[2]);
        EXPECT_EQ(row[10 + 3 * static_cast<size_t>(k)], g.log_scales[2].x());
        EXPECT_EQ(row[13 + 3 * static_cast<size_t>(k)], g.rotations[2][0]);  // w
        EXPECT_EQ(row[16 + 3 * static_cast<size_t>(k)], g.rotations[2][3]);  // z
      }
    }
  }
}

TEST_F(PlyTest, GaussiansWithoutNormalsInFileAndPropertyOrderIndependent) {
  // Properties in a different order, no normals, extra property, double type for one.
  std::string h = "ply\nformat ascii 1.0\nelement vertex 2\n";
  for (const char* name :
       {"opacity", "rot_0", "rot_1", "rot_2", "rot_3", "x", "y", "z", "scale_0", "scale_1",
        "scale_2", "f_rest_2", "f_rest_0", "f_rest_1", "f_dc_0", "f_dc_1", "f_dc_2", "extra"}) {
    h += Str("property float ", name, "\n");
  }
  h += "end_header\n";
  h += "0.5 1 0 0 0 1 2 3 -1 -2 -3 0.3 0.1 0.2 7 8 9 42\n";
  h += "-0.5 0 1 0 0 4 5 6 -4 -5 -6 3 1 2 10 11 12 42\n";
  const std::string p = Write("g.ply", h);
  const GaussianCloud g = ReadGaussians(p);
  ASSERT_EQ(g.size(), 2u);
  EXPECT_TRUE(g.normals.empty());
  EXPECT_EQ(g.sh_rest_per_channel, 1);
  EXPECT_EQ(g.positions[1], Eigen::Vector3f(4, 5, 6));
  EXPECT_EQ(g.f_dc[0], Eigen::Vector3f(7, 8, 9));
  EXPECT_EQ(g.opacity_logits[1], -0.5f);
  EXPECT_EQ(g.log_scales[0], Eigen::Vector3f(-1, -2, -3));
  EXPECT_EQ(g.rotations[0], Eigen::Vector4f(1, 0, 0, 0));
  EXPECT_EQ(g.rotations[1], Eigen::Vector4f(0, 1, 0, 0));
  ASSERT_EQ(g.f_rest.size(), 6u);
  EXPECT_EQ(g.f_rest[0], 0.1f);
  EXPECT_EQ(g.f_rest[1], 0.2f);
  EXPECT_EQ(g.f_rest[2], 0.3f);
  EXPECT_EQ(g.f_rest[3], 1.0f);
}

TEST(PlyHelpers, ActivationAndShHelpers) {
  EXPECT_FLOAT_EQ(nsl::Sigmoid(0.0f), 0.5f);
  EXPECT_FLOAT_EQ(nsl::Logit(0.5f), 0.0f);
  for (float p : {0.01f, 0.3f, 0.9f, 0.999f}) EXPECT_NEAR(nsl::Sigmoid(nsl::Logit(p)), p, 1e-6f);
  EXPECT_TRUE(std::isinf(nsl::Logit(1.0f)));
  EXPECT_NEAR(kShC0, 0.5 / std::sqrt(std::acos(-1.0)), 1e-15);
  const Eigen::Vector3f rgb(0.5f, 0.0f, 1.0f);
  const Eigen::Vector3f dc = RgbToShDc(rgb);
  EXPECT_FLOAT_EQ(dc.x(), 0.0f);
  EXPECT_NEAR(dc.y(), -0.5 / kShC0, 1e-5);
  EXPECT_TRUE(ShDcToRgb(dc).isApprox(rgb, 1e-6f));
  EXPECT_NEAR(ShDcToRgb(Eigen::Vector3f(1, 1, 1)).x(), 0.5 + kShC0, 1e-7);
}

// ---------------------------------------------------------------------------------------------
// General reader: types, formats, skipping

TEST_F(PlyTest, AllScalarTypesInAllFormats) {
  struct Col {
    const char* type_name;
    PlyType type;
    double value;
  };
  const Col cols[] = {
      {"char", PlyType::kInt8, -128},          {"uchar", PlyType::kUInt8, 255},
      {"short", PlyType::kInt16, -32768},      {"ushort", PlyType::kUInt16, 65535},
      {"int", PlyType::kInt32, -2147483648.0}, {"uint", PlyType::kUInt32, 4294967295.0},
      {"float", PlyType::kFloat32, 1.5},       {"double", PlyType::kFloat64, 1e300},
      {"int8", PlyType::kInt8, 127},           {"uint8", PlyType::kUInt8, 0},
      {"int16", PlyType::kInt16, 32767},       {"uint16", PlyType::kUInt16, 1},
      {"int32", PlyType::kInt32, 2147483647},  {"uint32", PlyType::kUInt32, 7},
      {"float32", PlyType::kFloat32, -0.1f},   {"float64", PlyType::kFloat64, -0.1}};
  for (PlyFormat f : kAllFormats) {
    SCOPED_TRACE(FormatName(f));
    std::string h = Str("ply\nformat ", FormatName(f), " 1.0\ncomment all types\nobj_info test\n",
                        "element t 2\n");
    for (size_t i = 0; i < 16; ++i) h += Str("property ", cols[i].type_name, " p", i, "\n");
    h += "property list ushort double lst\nend_header\n";
    Body b(f);
    for (int row = 0; row < 2; ++row) {
      for (const auto& c : cols) b.V(c.type, row == 0 ? c.value : 0.0);
      b.V(PlyType::kUInt16, row == 0 ? 2 : 0);
      if (row == 0) b.V(PlyType::kFloat64, 0.25).V(PlyType::kFloat64, -1e-300);
      b.End();
    }
    const std::string p = Write(Str("types_", FormatName(f), ".ply"), h + b.str());
    const PlyData d = ReadPly(p);
    EXPECT_EQ(d.header.comments, std::vector<std::string>{"all types"});
    EXPECT_EQ(d.header.obj_info, std::vector<std::string>{"test"});
    const PlyElementData* t = d.Find("t");
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->count, 2u);
    for (size_t i = 0; i < 16; ++i) {
      const PlyPropertyData* pd = t->Find(Str("p", i));
      ASSERT_NE(pd, nullptr);
      ASSERT_EQ(pd->values.size(), 2u);
      EXPECT_EQ(pd->values[0], cols[i].type == PlyType::kFloat32
                                   ? static_cast<double>(static_cast<float>(cols[i].value))
                                   : cols[i].value)
          << cols[i].type_name;
      EXPECT_EQ(pd->values[1], 0.0);
      EXPECT_EQ(d.header.elements[0].properties[i].type, cols[i].type);
    }
    const PlyPropertyData* lst = t->Find("lst");
    ASSERT_NE(lst, nullptr);
    EXPECT_TRUE(lst->is_list);
    EXPECT_EQ(lst->offsets, (std::vector<uint64_t>{0, 2, 2}));
    EXPECT_EQ(lst->values, (std::vector<double>{0.25, -1e-300}));
  }
}

TEST_F(PlyTest, BigEndianMeshWrittenByHand) {
  std::string h =
      "ply\nformat binary_big_endian 1.0\ncomment hand made\n"
      "element vertex 5\nproperty double x\nproperty float y\nproperty short z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort extra\n"
      "element face 2\nproperty list uchar uint vertex_indices\nproperty int flags\n"
      "end_header\n";
  Body b(PlyFormat::kBinaryBigEndian);
  for (int i = 0; i < 5; ++i) {
    b.V(PlyType::kFloat64, 0.5 * i)
        .V(PlyType::kFloat32, -1.25 * i)
        .V(PlyType::kInt16, -300 + i)
        .V(PlyType::kUInt8, 10 * i)
        .V(PlyType::kUInt8, 200)
        .V(PlyType::kUInt8, 255 - i)
        .V(PlyType::kUInt16, 0xABCD);
  }
  b.V(PlyType::kUInt8, 4).V(PlyType::kUInt32, 0).V(PlyType::kUInt32, 1).V(PlyType::kUInt32, 2);
  b.V(PlyType::kUInt32, 3).V(PlyType::kInt32, -7);
  b.V(PlyType::kUInt8, 3).V(PlyType::kUInt32, 4).V(PlyType::kUInt32, 0).V(PlyType::kUInt32, 2);
  b.V(PlyType::kInt32, 9);
  const std::string p = Write("be.ply", h + b.str());
  const TriangleMesh m = ReadTriangleMesh(p);
  ASSERT_EQ(m.vertices.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(m.vertices[static_cast<size_t>(i)],
              Eigen::Vector3f(0.5f * static_cast<float>(i), -1.25f * static_cast<float>(i),
                              static_cast<float>(-300 + i)));
    EXPECT_EQ(
        m.colors[static_cast<size_t>(i)],
        (std::array<uint8_t, 3>{static_cast<uint8_t>(10 * i), 200, static_cast<uint8_t>(255 - i)}));
  }
  EXPECT_TRUE(m.normals.empty());
  ASSERT_EQ(m.faces.size(), 3u);  // quad -> 2 triangles, plus 1
  EXPECT_EQ(m.faces[0], (std::array<int32_t, 3>{0, 1, 2}));
  EXPECT_EQ(m.faces[1], (std::array<int32_t, 3>{0, 2, 3}));
  EXPECT_EQ(m.faces[2], (std::array<int32_t, 3>{4, 0, 2}));
  const PlyData d = ReadPly(p);
  EXPECT_EQ(d.Find("vertex")->Find("extra")->values[3], 0xABCD);
  EXPECT_EQ(d.Find("face")->Find("flags")->values, (std::vector<double>{-7, 9}));
}

TEST_F(PlyTest, SkipsUnknownElementsAndPropertiesInAllFormats) {
  for (PlyFormat f : kAllFormats) {
    SCOPED_TRACE(FormatName(f));
    const std::string h =
        Str("ply\nformat ", FormatName(f), " 1.0\n",
            "element camera 2\nproperty double a\nproperty short b\n",           // fixed size
            "element meta 1\nproperty list int ushort ids\nproperty uchar c\n",  // variable size
            "element vertex 3\nproperty uchar junk\nproperty float x\n",
            "property list uchar double junk_list\nproperty float y\nproperty double junk2\n",
            "property float z\nproperty float alpha\n",
            "element extra 2\nproperty list uint float values\n", "end_header\n");
    Body b(f);
    b.V(PlyType::kFloat64, 1.0).V(PlyType::kInt16, -2).End();
    b.V(PlyType::kFloat64, 3.0).V(PlyType::kInt16, 4).End();
    b.V(PlyType::kInt32, 3).V(PlyType::kUInt16, 1).V(PlyType::kUInt16, 2).V(PlyType::kUInt16, 3);
    b.V(PlyType::kUInt8, 9).End();
    for (int i = 0; i < 3; ++i) {
      b.V(PlyType::kUInt8, 77).F(i + 0.5).V(PlyType::kUInt8, static_cast<double>(i));
      for (int j = 0; j < i; ++j) b.V(PlyType::kFloat64, 1e10);
      b.F(-i).V(PlyType::kFloat64, 3.25).F(2 * i).F(0.5).End();
    }
    b.V(PlyType::kUInt32, 0).End();
    b.V(PlyType::kUInt32, 2).F(1).F(2).End();
    const std::string p = Write(Str("skip_", FormatName(f), ".ply"), h + b.str());
    const PointCloud c = ReadPointCloud(p);
    ASSERT_EQ(c.points.size(), 3u);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(c.points[static_cast<size_t>(i)],
                Eigen::Vector3f(static_cast<float>(i) + 0.5f, static_cast<float>(-i),
                                static_cast<float>(2 * i)));
    }
    EXPECT_TRUE(c.normals.empty());
    EXPECT_TRUE(c.colors.empty());
    const PlyData d = ReadPly(p);
    EXPECT_EQ(d.Find("extra")->Find("values")->offsets, (std::vector<uint64_t>{0, 0, 2}));
    EXPECT_EQ(d.Find("camera")->Find("b")->values, (std::vector<double>{-2, 4}));
  }
}

TEST_F(PlyTest, CrlfHeaderAndAsciiBody) {
  const std::string ascii =
      "ply\r\nformat ascii 1.0\r\ncomment windows\r\nelement vertex 2\r\n"
      "property float x\r\nproperty float y\r\nproperty float z\r\n"
      "property float nx\r\nproperty float ny\r\nproperty float nz\r\n"
      "end_header\r\n1 2 3 0 0 1\r\n\r\n4 5 6 1 0 0\r\n";
  const std::string p = Write("crlf.ply", ascii);
  const PointCloud c = ReadPointCloud(p);
  ASSERT_EQ(c.points.size(), 2u);
  EXPECT_EQ(c.points[1], Eigen::Vector3f(4, 5, 6));
  EXPECT_EQ(c.normals[0], Eigen::Vector3f(0, 0, 1));
  EXPECT_EQ(ReadPlyHeader(p).comments, std::vector<std::string>{"windows"});

  Body b(PlyFormat::kBinaryLittleEndian);
  b.F(13).F(10).F(-1);  // 13 = '\r' and 10 = '\n' as leading bytes would not matter anyway
  const std::string bin =
      "ply\r\nformat binary_little_endian 1.0\r\nelement vertex 1\r\n"
      "property float x\r\nproperty float y\r\nproperty float z\r\nend_header\r\n";
  const std::string pb = Write("crlf_bin.ply", bin + b.str());
  EXPECT_EQ(ReadPointCloud(pb).points[0], Eigen::Vector3f(13, 10, -1));
}

TEST_F(PlyTest, PolygonsAreFanTriangulatedAndVertexIndexAliasWorks) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\n"
      "property float z\nelement face 3\nproperty list uchar int vertex_index\n"
      "property uchar red\nend_header\n"
      "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 2 0\n-1 0.5 0\n"
      "3 0 1 2 10\n4 0 1 2 3 20\n6 0 1 2 4 3 5 30\n";
  const TriangleMesh m = ReadTriangleMesh(Write("poly.ply", ply));
  const std::vector<std::array<int32_t, 3>> expected = {{0, 1, 2}, {0, 1, 2}, {0, 2, 3}, {0, 1, 2},
                                                        {0, 2, 4}, {0, 4, 3}, {0, 3, 5}};
  EXPECT_EQ(m.faces, expected);
}

TEST_F(PlyTest, ColoursAsFloatAndUshort) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nproperty float red\nproperty double green\nproperty ushort blue\n"
      "end_header\n0 0 0 0 1 0\n0 0 0 0.5 1.5 65535\n0 0 0 1 -0.2 257\n";
  const PointCloud c = ReadPointCloud(Write("fcol.ply", ply));
  ASSERT_EQ(c.colors.size(), 3u);
  EXPECT_EQ(c.colors[0], (std::array<uint8_t, 3>{0, 255, 0}));
  EXPECT_EQ(c.colors[1], (std::array<uint8_t, 3>{128, 255, 255}));
  EXPECT_EQ(c.colors[2], (std::array<uint8_t, 3>{255, 0, 1}));
}

// ---------------------------------------------------------------------------------------------
// Malformed input: every case throws nsl::Error naming the file.

const char* kXyzHeader =
    "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";

TEST_F(PlyTest, MissingFileAndDirectory) {
  const std::string p = Path("does_not_exist.ply");
  ExpectError([&] { ReadPointCloud(p); }, p, "does not exist");
  ExpectError([&] { ReadTriangleMesh(p); }, p, "does not exist");
  ExpectError([&] { ReadGaussians(p); }, p, "does not exist");
  ExpectError([&] { ReadPly(p); }, p, "does not exist");
  const std::string d = dir_.string();
  ExpectError([&] { ReadPointCloud(d); }, d, "not a regular file");
}

TEST_F(PlyTest, NotAPlyFile) {
  const std::string cases[] = {
      "",          "PLY\nformat ascii 1.0\n", "plyx\n", "hello world", std::string(100000, '\x01'),
      "ply \x01\n"};
  int i = 0;
  for (const auto& bytes : cases) {
    const std::string p = Write(Str("notply_", i++, ".ply"), bytes);
    ExpectError([&] { ReadPointCloud(p); }, p, "not a PLY file");
  }
}

TEST_F(PlyTest, BadFormatLine) {
  const std::string cases[] = {"format binary 1.0", "format ascii 2.0", "format ascii",
                               "format binary_little_endian 1.0 extra", "format ascii one"};
  int i = 0;
  for (const auto& line : cases) {
    const std::string p = Write(Str("fmt_", i++, ".ply"), "ply\n" + line + "\n" + kXyzHeader);
    ExpectError([&] { ReadPointCloud(p); }, p, "bad format line");
  }
  const std::string p1 = Write("nofmt.ply", std::string("ply\n") + kXyzHeader);
  ExpectError([&] { ReadPointCloud(p1); }, p1, "no format line");
  const std::string p2 =
      Write("latefmt.ply", "ply\nelement vertex 0\nformat ascii 1.0\nend_header\n");
  ExpectError([&] { ReadPointCloud(p2); }, p2, "before the elements");
}

TEST_F(PlyTest, HeaderErrors) {
  struct Case {
    std::string header;
    std::string message;
  };
  const Case cases[] = {
      {"element vertex 1\nproperty flaot x\nend_header\n", "unknown type 'flaot'"},
      {"element face 1\nproperty list uchar integer vi\nend_header\n", "unknown type 'integer'"},
      {"element face 1\nproperty list float int vi\nend_header\n", "list count type"},
      {"element face 1\nproperty list uchar int\nend_header\n", "bad property list line"},
      {"element vertex 1\nproperty float\nend_header\n", "bad property line"},
      {"property float x\nelement vertex 1\nend_header\n", "property before any element"},
      {"element vertex -5\nend_header\n", "bad element count"},
      {"element vertex abc\nend_header\n", "bad element count"},
      {"element vertex 99999999999999999999\nend_header\n", "bad element count"},
      {"element vertex\nend_header\n", "bad element line"},
      {"element vertex 1\nproperty float x\nproperty float x\nend_header\n", "repeated property"},
      {"element vertex 0\nelement vertex 0\nend_header\n", "repeated element"},
      {"element vertex 1\nproperty float x\nbogus line\nend_header\n", "unknown header keyword"},
      {"element vertex 1\nproperty float x\n", "no end_header"},
      {"", "no end_header"},
      {"element vertex 1\nproperty float x\nend_header extra\n", "bad end_header"},
  };
  int i = 0;
  for (const auto& c : cases) {
    const std::string p = Write(Str("hdr_", i++, ".ply"), "ply\nformat ascii 1.0\n" + c.header);
    SCOPED_TRACE(c.header);
    ExpectError([&] { ReadPly(p); }, p, c.message);
  }
  // The header line number is named.
  const std::string p =
      Write("line.ply", "ply\nformat ascii 1.0\ncomment x\nelement v 1\nproperty foo x\n");
  ExpectError([&] { ReadPly(p); }, p, p + ":5:");
}

TEST_F(PlyTest, TruncatedBinaryData) {
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n";
  Body b(PlyFormat::kBinaryLittleEndian);
  for (int i = 0; i < 4; ++i) b.F(i).F(i).F(i);
  const std::string p = Write("trunc.ply", header + b.str());
  ExpectError([&] { ReadPointCloud(p); }, p, "expected 10 vertex elements, file ends after 4");
  b.F(1).F(2);  // a partial fifth vertex
  const std::string p2 = Write("trunc2.ply", header + b.str());
  ExpectError([&] { ReadPointCloud(p2); }, p2, "expected 10 vertex elements, file ends after 4");
  ExpectError([&] { ReadPly(p2); }, p2, "file ends after 4");

  // Truncated inside a variable-size element.
  const std::string mh =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 3\nproperty list uchar int vertex_indices\n"
      "end_header\n";
  Body m(PlyFormat::kBinaryLittleEndian);
  for (int i = 0; i < 3; ++i) m.F(i).F(0).F(0);
  m.V(PlyType::kUInt8, 3).V(PlyType::kInt32, 0).V(PlyType::kInt32, 1).V(PlyType::kInt32, 2);
  m.V(PlyType::kUInt8, 3).V(PlyType::kInt32, 0);
  m.V(PlyType::kUInt8, 3);
  const std::string p3 = Write("trunc3.ply", mh + m.str());
  ExpectError([&] { ReadTriangleMesh(p3); }, p3, "expected 3 face elements, file ends after 1");

  // A declared count far larger than the file: rejected before allocating anything.
  const std::string huge =
      "ply\nformat binary_little_endian 1.0\nelement vertex 4611686018427387904\n"
      "property double x\nproperty double y\nproperty double z\nend_header\n";
  const std::string p4 = Write("huge.ply", huge + b.str());
  ExpectError([&] { ReadPointCloud(p4); }, p4, "expected 4611686018427387904 vertex elements");
  ExpectError([&] { ReadPlyHeader(p4); }, p4, "file ends after 2");
  const std::string hugeg =
      "ply\nformat binary_little_endian 1.0\nelement vertex 900000000000\n"
      "property float x\nend_header\n";
  const std::string p5 = Write("hugeg.ply", hugeg);
  ExpectError([&] { ReadGaussians(p5); }, p5, "expected 900000000000 vertex elements");
  const std::string hugef =
      "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n"
      "element face 900000000000\nproperty list uchar int vertex_indices\nend_header\n123";
  const std::string p6 = Write("hugef.ply", hugef);
  ExpectError([&] { ReadPly(p6); }, p6, "expected 900000000000 face elements");
}

TEST_F(PlyTest, TruncatedAsciiData) {
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n";
  const std::string p = Write("trunc.ply", header +
                                               "1.00000000 2.00000000 3.00000000\n"
                                               "1.00000000 2.00000000 3.00000000\n"
                                               "1.00000000 2.00000000 3.00000000\n");
  ExpectError([&] { ReadPointCloud(p); }, p, "expected 5 vertex elements, file ends after 3");
  const std::string p2 = Write("short.ply", header + "1 2 3\n");
  ExpectError([&] { ReadPointCloud(p2); }, p2, "expected 5 vertex elements");
  const std::string huge =
      "ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nend_header\n1\n";
  const std::string p3 = Write("huge.ply", huge);
  ExpectError([&] { ReadPointCloud(p3); }, p3, "too short");
}

TEST_F(PlyTest, AsciiValueErrorsNameTheLine) {
  const std::string header = std::string("ply\nformat ascii 1.0\ncomment c\n") + kXyzHeader;
  // Header is 8 lines; vertex rows are lines 9, 10, 11.
  struct Case {
    std::string body;
    std::string message;
  };
  const Case cases[] = {
      {"1 2 3\n4 abc 6\n7 8 9\n", ":10: property 'y' of vertex 1 is not a number: 'abc'"},
      {"1 2 3\n4 5 6\n7 8 9x\n", ":11: property 'z' of vertex 2 is not a number: '9x'"},
      {"1.5 2.5 3.5\n4.5 5.5\n7.5 8.5 9.5\n", ":10: too few values for vertex 1"},
      {"1 2 3 4\n4 5 6\n7 8 9\n", ":9: 1 extra values for vertex 0"},
      {"1 2 3\n4 5 6\n7 8 1e999\n", ":11: property 'z' of vertex 2 is out of range"},
      {"1 2 3\n4 5 6\n7 8 --1\n", ":11: property 'z' of vertex 2 is not a number: '--1'"},
      {"1 2 3\n4 5 6\n7 8 0x10\n", ":11: property 'z' of vertex 2 is not a number: '0x10'"},
  };
  int i = 0;
  for (const auto& c : cases) {
    const std::string p = Write(Str("val_", i++, ".ply"), header + c.body);
    SCOPED_TRACE(c.body);
    ExpectError([&] { ReadPointCloud(p); }, p, p + c.message);
  }
  // Integer properties must hold integers within range.
  const std::string ih =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar "
      "blue\nend_header\n";
  const std::string p1 = Write("int1.ply", ih + "0 0 0 300 0 0\n");
  ExpectError([&] { ReadPointCloud(p1); }, p1, "out of range for uchar: '300'");
  const std::string p2 = Write("int2.ply", ih + "0 0 0 1.5 0 0\n");
  ExpectError([&] { ReadPointCloud(p2); }, p2, "is not an integer: '1.5'");
  const std::string p3 = Write("int3.ply", ih + "0 0 0 -1 0 0\n");
  ExpectError([&] { ReadPointCloud(p3); }, p3, "out of range for uchar: '-1'");
  // Accepted forms: leading '+', integral float text for an integer type, tiny float underflow.
  const std::string p4 = Write("ok.ply", ih + "+1 1e-60 -2.5e+1 255.0 +7 1e2\n");
  const PointCloud c = ReadPointCloud(p4);
  EXPECT_EQ(c.points[0], Eigen::Vector3f(1, 0, -25));
  EXPECT_EQ(c.colors[0], (std::array<uint8_t, 3>{255, 7, 100}));
}

TEST_F(PlyTest, MissingRequiredPropertiesAndElements) {
  const std::string p1 = Write("noz.ply",
                               "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                               "property float y\nend_header\n1 2\n");
  ExpectError([&] { ReadPointCloud(p1); }, p1, "missing required property 'z'");
  ExpectError([&] { ReadGaussians(p1); }, p1, "missing required property 'z'");
  const std::string p2 = Write("novertex.ply",
                               "ply\nformat ascii 1.0\nelement point 1\nproperty float x\n"
                               "end_header\n1\n");
  ExpectError([&] { ReadPointCloud(p2); }, p2, "missing required element 'vertex'");
  const std::string p3 = Write(
      "noface.ply", std::string("ply\nformat ascii 1.0\n") + kXyzHeader + "1 2 3\n1 2 3\n1 2 3\n");
  ExpectError([&] { ReadTriangleMesh(p3); }, p3, "missing required element 'face'");
  ExpectError([&] { ReadGaussians(p3); }, p3, "missing required property 'f_dc_0'");
  const std::string p4 = Write("partialn.ply",
                               "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                               "property float y\nproperty float z\nproperty float nx\n"
                               "property float ny\nend_header\n1 2 3 0 1\n");
  ExpectError([&] { ReadPointCloud(p4); }, p4, "missing required property 'nz'");
  const std::string p5 = Write("faceprop.ply",
                               "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                               "property float y\nproperty float z\nelement face 0\n"
                               "property list uchar int indices\nend_header\n");
  ExpectError([&] { ReadTriangleMesh(p5); }, p5, "'vertex_indices'");
  const std::string p6 = Write("facescalar.ply",
                               "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                               "property float y\nproperty float z\nelement face 0\n"
                               "property int vertex_indices\nend_header\n");
  ExpectError([&] { ReadTriangleMesh(p6); }, p6, "must be a list");
  const std::string p7 = Write("xlist.ply",
                               "ply\nformat ascii 1.0\nelement vertex 0\n"
                               "property list uchar float x\nproperty float y\nproperty float z\n"
                               "end_header\n");
  ExpectError([&] { ReadPointCloud(p7); }, p7, "must be a scalar");

  // Gaussians: one required property missing, bad f_rest sets.
  const GaussianCloud g = MakeGaussians(2, 0, false);
  const std::string pg = Path("g.ply");
  WriteGaussians(pg, g);
  std::string bytes = ReadAll(pg);
  const std::string no_opacity = [&] {
    std::string s = bytes;
    const size_t at = s.find("property float opacity\n");
    s.replace(at, 23, "property float opacitx\n");
    return s;
  }();
  const std::string p8 = Write("g_noopacity.ply", no_opacity);
  ExpectError([&] { ReadGaussians(p8); }, p8, "missing required property 'opacity'");
  auto gaussian_ascii = [](const std::string& rest_props) {
    std::string h = "ply\nformat ascii 1.0\nelement vertex 0\n";
    for (const char* n : {"x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0",
                          "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"}) {
      h += Str("property float ", n, "\n");
    }
    return h + rest_props + "end_header\n";
  };
  const std::string p9 = Write("g_rest_gap.ply", gaussian_ascii("property float f_rest_0\n"
                                                                "property float f_rest_2\n"
                                                                "property float f_rest_3\n"));
  ExpectError([&] { ReadGaussians(p9); }, p9, "f_rest_1 is missing");
  const std::string p10 = Write("g_rest_3.ply", gaussian_ascii("property float f_rest_0\n"
                                                               "property float f_rest_1\n"));
  ExpectError([&] { ReadGaussians(p10); }, p10, "not a multiple of 3");
  const std::string p11 = Write("g_rest_name.ply", gaussian_ascii("property float f_rest_x\n"));
  ExpectError([&] { ReadGaussians(p11); }, p11, "bad property name 'f_rest_x'");
  const std::string p12 = Write("g_rest_dup.ply", gaussian_ascii("property float f_rest_0\n"
                                                                 "property float f_rest_00\n"
                                                                 "property float f_rest_1\n"));
  ExpectError([&] { ReadGaussians(p12); }, p12, "appears twice");
}

TEST_F(PlyTest, ListCountNegativeOrAbsurd) {
  const std::string header_bin =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 2\nproperty list char int vertex_indices\n"
      "end_header\n";
  Body b(PlyFormat::kBinaryLittleEndian);
  for (int i = 0; i < 3; ++i) b.F(i).F(0).F(0);
  Body neg = b;
  neg.V(PlyType::kInt8, 3).V(PlyType::kInt32, 0).V(PlyType::kInt32, 1).V(PlyType::kInt32, 2);
  neg.V(PlyType::kInt8, -1).V(PlyType::kInt32, 0);
  const std::string p1 = Write("neg.ply", header_bin + neg.str());
  ExpectError([&] { ReadTriangleMesh(p1); }, p1,
              "face 1: list 'vertex_indices' has negative count -1");
  ExpectError([&] { ReadPly(p1); }, p1, "negative count");

  const std::string header_uint =
      "ply\nformat binary_big_endian 1.0\nelement face 1\nproperty list uint int vertex_indices\n"
      "element vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  Body huge(PlyFormat::kBinaryBigEndian);
  huge.V(PlyType::kUInt32, 4294967295.0).V(PlyType::kInt32, 0).V(PlyType::kInt32, 1);
  const std::string p2 = Write("absurd.ply", header_uint + huge.str());
  ExpectError([&] { ReadTriangleMesh(p2); }, p2, "count 4294967295 is absurd");

  const std::string ascii = std::string("ply\nformat ascii 1.0\n") +
                            "element vertex 3\nproperty float x\nproperty float y\n"
                            "property float z\nelement face 1\n"
                            "property list uchar int vertex_indices\nend_header\n"
                            "0 0 0\n1 0 0\n0 1 0\n";
  const std::string p3 =
      Write("neg_ascii.ply",
            std::string(ascii).replace(ascii.find("uchar int"), 9, "int int") + "-1 0 1 2\n");
  ExpectError([&] { ReadTriangleMesh(p3); }, p3,
              p3 + ":13: face 0: list 'vertex_indices' has negative count");
  const std::string p4 = Write("absurd_ascii.ply", ascii + "200 0 1 2\n");
  ExpectError([&] { ReadTriangleMesh(p4); }, p4, "count 200 is absurd");
  const std::string p5 = Write("uchar_ascii.ply", ascii + "-1 0 1 2\n");
  ExpectError([&] { ReadTriangleMesh(p5); }, p5, "out of range for uchar");
}

TEST_F(PlyTest, NonFinitePositionsNameTheElement) {
  for (PlyFormat f : kAllFormats) {
    SCOPED_TRACE(FormatName(f));
    const std::string h = Str("ply\nformat ", FormatName(f), " 1.0\n", kXyzHeader);
    for (double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity()}) {
      Body b(f);
      b.F(0).F(0).F(0).End().F(1).F(1).F(1).End().F(2).F(bad).F(2).End();
      const std::string p = Write(Str("nan_", FormatName(f), ".ply"), h + b.str());
      ExpectError([&] { ReadPointCloud(p); }, p, "vertex 2: position is not finite");
      ExpectError([&] { ReadGaussians(p); }, p, "missing required property");
    }
  }
  // A double too large for float becomes inf: rejected as well.
  const std::string p = Write("big.ply",
                              "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\n"
                              "property double y\nproperty double z\nend_header\n0 1e300 0\n");
  ExpectError([&] { ReadPointCloud(p); }, p, "vertex 0: position is not finite");
  // Non-finite normals, and non-finite Gaussian values.
  const std::string pn = Write("nann.ply",
                               "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                               "property float y\nproperty float z\nproperty float nx\n"
                               "property float ny\nproperty float nz\nend_header\n"
                               "0 0 0 0 0 1\n0 0 0 nan 0 1\n");
  ExpectError([&] { ReadPointCloud(pn); }, pn, "vertex 1: normal is not finite");
  GaussianCloud g = MakeGaussians(3, 1, false);
  const std::string pg = Path("g.ply");
  WriteGaussians(pg, g);
  std::string bytes = ReadAll(pg);
  const float inf = std::numeric_limits<float>::infinity();
  const size_t header_size = ExpectedGaussianHeader(3, 1).size();
  std::memcpy(&bytes[header_size + (2 * 20 + 12) * 4], &inf, 4);  // Gaussian 2, opacity
  const std::string pg2 = Write("g_inf.ply", bytes);
  ExpectError([&] { ReadGaussians(pg2); }, pg2, "vertex 2: property 'opacity' is not finite");
  std::memcpy(&bytes[header_size + (1 * 20 + 1) * 4], &inf, 4);  // Gaussian 1, y
  const std::string pg3 = Write("g_inf2.ply", bytes);
  ExpectError([&] { ReadGaussians(pg3); }, pg3, "vertex 1: position is not finite");
}

TEST_F(PlyTest, FaceIndicesValidated) {
  const std::string h =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 2\nproperty list uchar float vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  const std::string p1 = Write("f1.ply", h + "3 0 1 3\n");
  ExpectError([&] { ReadTriangleMesh(p1); }, p1, "face 1: vertex index 3 out of range [0, 3)");
  const std::string p2 = Write("f2.ply", h + "3 0 -1 2\n");
  ExpectError([&] { ReadTriangleMesh(p2); }, p2, "face 1: vertex index -1 out of range");
  const std::string p3 = Write("f3.ply", h + "3 0 0.5 2\n");
  ExpectError([&] { ReadTriangleMesh(p3); }, p3, "face 1: vertex index 0.5");
  const std::string p4 = Write("f4.ply", h + "2 0 1\n");
  ExpectError([&] { ReadTriangleMesh(p4); }, p4, "face 1 has only 2 vertices");
  const std::string p5 = Write("f5.ply", h + "3 0 nan 1\n");
  ExpectError([&] { ReadTriangleMesh(p5); }, p5, "face 1: vertex index nan");
}

TEST_F(PlyTest, WritersValidateInput) {
  PointCloud c = MakeCloud(3, true, true);
  c.normals.pop_back();
  const std::string p = Path("w.ply");
  ExpectError([&] { WritePointCloud(p, c); }, p, "2 normals for 3 vertices");
  c = MakeCloud(3, false, true);
  c.colors.push_back({});
  ExpectError([&] { WritePointCloud(p, c); }, p, "4 colors for 3 vertices");
  c = MakeCloud(3, false, false);
  c.points[1].y() = std::numeric_limits<float>::quiet_NaN();
  ExpectError([&] { WritePointCloud(p, c, false); }, p, "vertex 1: position is not finite");

  TriangleMesh m;
  m.vertices = MakeCloud(3, false, false).points;
  m.faces = {{0, 1, 2}, {0, 3, 1}};
  ExpectError([&] { WriteTriangleMesh(p, m); }, p, "face 1: vertex index 3 out of range");

  GaussianCloud g = MakeGaussians(2, 1, false);
  g.f_rest.pop_back();
  ExpectError([&] { WriteGaussians(p, g); }, p, "f_rest has 5 values");
  g = MakeGaussians(2, 0, false);
  g.rotations.pop_back();
  ExpectError([&] { WriteGaussians(p, g); }, p, "1 rotations for 2 Gaussians");
  g = MakeGaussians(2, 0, false);
  g.log_scales[1].x() = std::numeric_limits<float>::infinity();
  ExpectError([&] { WriteGaussians(p, g); }, p, "Gaussian 1 has a non-finite value");

  const std::string bad_dir = Path("no/such/dir/x.ply");
  ExpectError([&] { WritePointCloud(bad_dir, MakeCloud(1, false, false)); }, bad_dir,
              "cannot open for writing");
}

// Every prefix and many random byte corruptions of valid files either read or throw nsl::Error
// (never another exception, a crash or an out-of-bounds read; run under ASan to check the last).
TEST_F(PlyTest, CorruptedFilesNeverCrash) {
  TriangleMesh mesh;
  const PointCloud c = MakeCloud(6, true, true);
  mesh.vertices = c.points;
  mesh.normals = c.normals;
  mesh.colors = c.colors;
  mesh.faces = {{0, 1, 2}, {3, 4, 5}, {0, 2, 4}};
  std::vector<std::string> originals;
  for (bool binary : {true, false}) {
    const std::string p = Path(Str("orig_", binary, ".ply"));
    WriteTriangleMesh(p, mesh, binary);
    originals.push_back(ReadAll(p));
  }
  {
    const std::string p = Path("orig_g.ply");
    WriteGaussians(p, MakeGaussians(3, 1, true));
    originals.push_back(ReadAll(p));
  }
  auto try_all = [&](const std::string& bytes) {
    const std::string p = Write("mutant.ply", bytes);
    try {
      ReadTriangleMesh(p);
    } catch (const Error&) {
    }
    try {
      ReadPointCloud(p);
    } catch (const Error&) {
    }
    try {
      ReadGaussians(p);
    } catch (const Error&) {
    }
    try {
      ReadPly(p);
    } catch (const Error&) {
    }
  };
  uint32_t state = 12345;
  auto rnd = [&]() {
    state = state * 1664525u + 1013904223u;
    return state >> 8;
  };
  for (const auto& orig : originals) {
    for (size_t n = 0; n < orig.size(); ++n) try_all(orig.substr(0, n));
    for (int trial = 0; trial < 300; ++trial) {
      std::string m = orig;
      const int flips = 1 + static_cast<int>(rnd() % 4);
      for (int f = 0; f < flips; ++f) {
        const size_t at = rnd() % m.size();
        const uint32_t kind = rnd() % 4;
        if (kind == 0) {
          m[at] = static_cast<char>(rnd() & 0xFF);
        } else if (kind == 1) {
          m[at] = static_cast<char>("0123456789 -\n\xff"[rnd() % 14]);
        } else if (kind == 2) {
          m.erase(at, 1 + rnd() % 8);
          if (m.empty()) m = "p";
        } else {
          m.insert(at, 1, static_cast<char>("9 \n-"[rnd() % 4]));
        }
      }
      try_all(m);
    }
  }
}

}  // namespace
}  // namespace nsl::io
