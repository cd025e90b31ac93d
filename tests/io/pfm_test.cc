#include "nslslam/io/pfm.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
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

std::string FloatBytes(const std::vector<float>& values, bool big_endian) {
  std::string s;
  for (float v : values) {
    char b[4];
    std::memcpy(b, &v, 4);
    if (big_endian == HostLittle()) std::reverse(b, b + 4);
    s.append(b, 4);
  }
  return s;
}

uint32_t Bits(float v) {
  uint32_t u = 0;
  std::memcpy(&u, &v, 4);
  return u;
}

class PfmTest : public ::testing::Test {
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

template <typename F>
void ExpectError(F&& f, const std::string& path, const std::string& part) {
  test::ExpectErrorContaining(std::forward<F>(f), {path, part});
}

ImageF32 MakeImage(int w, int h) {
  ImageF32 img(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      img(x, y) = static_cast<float>(x) + 0.001f * static_cast<float>(y) - 2.5f;
    }
  }
  img(0, 0) = -0.0f;
  img(1, 0) = std::numeric_limits<float>::infinity();
  img(2, 0) = std::numeric_limits<float>::denorm_min();
  return img;
}

void ExpectSameBits(const ImageF32& a, const ImageF32& b) {
  ASSERT_EQ(a.width(), b.width());
  ASSERT_EQ(a.height(), b.height());
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.width(); ++x) {
      ASSERT_EQ(Bits(a(x, y)), Bits(b(x, y))) << x << "," << y;
    }
  }
}

TEST_F(PfmTest, RoundTripIsExactAndStoredBottomToTop) {
  const ImageF32 img = MakeImage(7, 5);
  const std::string p = Path("a.pfm");
  WritePfm(p, img);
  ExpectSameBits(ReadPfm(p), img);

  const std::string bytes = ReadAll(p);
  const std::string header = "Pf\n7 5\n-1\n";
  ASSERT_EQ(bytes.size(), header.size() + 7 * 5 * 4);
  EXPECT_EQ(bytes.substr(0, header.size()), header);
  // The first stored row is the bottom image row, little endian.
  EXPECT_EQ(bytes.substr(header.size(), 4), FloatBytes({img(0, 4)}, false));
  EXPECT_EQ(bytes.substr(header.size() + 4 * 7 * 4, 4), FloatBytes({img(0, 0)}, false));
}

TEST_F(PfmTest, ThreeChannelRoundTripAndChannelZero) {
  std::vector<ImageF32> ch = {MakeImage(4, 3), MakeImage(4, 3), MakeImage(4, 3)};
  ch[1](3, 2) = 42.0f;
  ch[2](0, 1) = -7.0f;
  const std::string p = Path("rgb.pfm");
  WritePfmChannels(p, ch);
  EXPECT_EQ(ReadAll(p).substr(0, 3), "PF\n");
  const std::vector<ImageF32> back = ReadPfmChannels(p);
  ASSERT_EQ(back.size(), 3u);
  for (size_t c = 0; c < 3; ++c) ExpectSameBits(back[c], ch[c]);
  ExpectSameBits(ReadPfm(p), ch[0]);
  EXPECT_EQ(ReadPfmChannels(Path("rgb.pfm"))[1](3, 2), 42.0f);
}

TEST_F(PfmTest, BigEndianAndThreeChannelFilesWrittenByHand) {
  // 3x2, big endian (positive scale), rows bottom to top: bottom row first.
  const std::string be = "Pf\n3 2\n1.0\n" + FloatBytes({10, 11, 12, 0, 1, 2}, true);
  const ImageF32 img = ReadPfm(Write("be.pfm", be));
  ASSERT_EQ(img.width(), 3);
  ASSERT_EQ(img.height(), 2);
  EXPECT_EQ(img(0, 0), 0.0f);
  EXPECT_EQ(img(2, 0), 2.0f);
  EXPECT_EQ(img(0, 1), 10.0f);
  EXPECT_EQ(img(2, 1), 12.0f);

  // 2x1 interleaved RGB, little endian, with the width/height on separate tokens and a
  // scale other than 1.
  const std::string rgb = "PF\n2\n1\n-0.5\n" + FloatBytes({1, 2, 3, 4, 5, 6}, false);
  const std::string p = Write("rgb.pfm", rgb);
  const std::vector<ImageF32> ch = ReadPfmChannels(p);
  ASSERT_EQ(ch.size(), 3u);
  EXPECT_EQ(ch[0](0, 0), 1.0f);
  EXPECT_EQ(ch[1](0, 0), 2.0f);
  EXPECT_EQ(ch[2](1, 0), 6.0f);
  EXPECT_EQ(ReadPfm(p)(1, 0), 4.0f);

  // CRLF header lines.
  const std::string crlf = "Pf\r\n2 1\r\n-1\r\n" + FloatBytes({10, 13}, false);
  const ImageF32 c = ReadPfm(Write("crlf.pfm", crlf));
  EXPECT_EQ(c(0, 0), 10.0f);
  EXPECT_EQ(c(1, 0), 13.0f);
}

TEST_F(PfmTest, MalformedFilesThrowNamingTheFile) {
  const std::string missing = Path("missing.pfm");
  ExpectError([&] { ReadPfm(missing); }, missing, "does not exist");
  ExpectError([&] { ReadPfm(dir_.string()); }, dir_.string(), "not a regular file");

  struct Case {
    std::string bytes;
    std::string message;
  };
  const std::string four = FloatBytes({1, 2, 3, 4}, false);
  const Case cases[] = {
      {"", "bad magic"},
      {"P5\n2 2\n255\n" + four, "bad magic 'P5'"},
      {"pf\n2 2\n-1\n" + four, "bad magic 'pf'"},
      {"Pfx\n2 2\n-1\n" + four, "bad magic"},
      {"Pf", "bad magic"},
      {"Pf\n0 2\n-1\n" + four, "bad PFM dimensions '0 2'"},
      {"Pf\n-2 2\n-1\n" + four, "bad PFM dimensions"},
      {"Pf\n2 abc\n-1\n" + four, "bad PFM dimensions"},
      {"Pf\n2.5 2\n-1\n" + four, "bad PFM dimensions"},
      {"Pf\n2\n", "bad PFM dimensions"},
      {"Pf\n1234567890 2\n-1\n" + four, "bad PFM dimensions"},
      {"Pf\n2 2\n0\n" + four, "bad PFM scale '0'"},
      {"Pf\n2 2\nabc\n" + four, "bad PFM scale"},
      {"Pf\n2 2\nnan\n" + four, "bad PFM scale"},
      {"Pf\n2 2\n", "bad PFM scale"},
      {"Pf\n2 2\n-1\n" + FloatBytes({1, 2, 3}, false), "truncated data: expected 2x2x1 floats"},
      {"Pf\n2 2\n-1\n", "truncated data"},
      {"PF\n2 2\n-1\n" + four, "truncated data: expected 2x2x3 floats (48 bytes)"},
      {"Pf\n99999999 99999999\n-1\n" + four, "truncated data"},
      {"Pf\n2 2\n-1\n" + four + "x", "1 unexpected trailing bytes"},
      {std::string(1000, 'P'), "bad magic"},
  };
  int i = 0;
  for (const auto& c : cases) {
    const std::string p = Write(Str("bad_", i++, ".pfm"), c.bytes);
    SCOPED_TRACE(c.message);
    ExpectError([&] { ReadPfm(p); }, p, c.message);
    ExpectError([&] { ReadPfmChannels(p); }, p, c.message);
  }
}

TEST_F(PfmTest, WriteRejectsBadInput) {
  const std::string p = Path("w.pfm");
  ExpectError([&] { WritePfm(p, ImageF32()); }, p, "empty");
  ExpectError([&] { WritePfmChannels(p, {ImageF32(2, 2), ImageF32(2, 2)}); }, p, "2 channels");
  ExpectError(
      [&] {
        WritePfmChannels(p, {ImageF32(2, 2), ImageF32(2, 3), ImageF32(2, 2)});
      },
      p, "differ in size");
  const std::string bad = Path("no/such/dir/x.pfm");
  ExpectError([&] { WritePfm(bad, ImageF32(1, 1)); }, bad, "cannot open for writing");
}

TEST(PfmRealData, SceneFlowDisparity) {
  const std::string path =
      std::string(NSL_SHARED_DIR) + "/data/stereo/SCENE_FLOW/disparity/left/A-0032-0006.pfm";
  if (!fs::exists(path)) GTEST_SKIP() << "not found: " << path;
  const ImageF32 d = ReadPfm(path);
  ASSERT_EQ(d.width(), 960);
  ASSERT_EQ(d.height(), 540);
  float lo = std::numeric_limits<float>::infinity();
  float hi = -lo;
  for (float v : d.pixels()) {
    ASSERT_TRUE(std::isfinite(v));
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  EXPECT_NEAR(lo, 1.2f, 0.1f);
  EXPECT_NEAR(hi, 130.4f, 0.1f);
  EXPECT_GT(lo, 0.0f);  // dense: every pixel has a disparity
  EXPECT_EQ(ReadPfmChannels(path).size(), 1u);
}

TEST_F(PfmTest, EveryPrefixAndCorruptionEitherReadsOrThrows) {
  const std::string p0 = Path("orig.pfm");
  WritePfm(p0, MakeImage(5, 4));
  const std::string orig = ReadAll(p0);
  for (size_t n = 0; n < orig.size(); ++n) {
    const std::string p = Write("prefix.pfm", orig.substr(0, n));
    EXPECT_THROW(ReadPfm(p), Error) << n;
  }
  for (size_t at = 0; at < 12; ++at) {
    for (char ch : {'0', '9', ' ', '\n', '-', 'x', '\0'}) {
      std::string m = orig;
      m[at] = ch;
      const std::string p = Write("mutant.pfm", m);
      try {
        ReadPfmChannels(p);
      } catch (const Error&) {
      }
    }
  }
}

}  // namespace
}  // namespace nsl::io
