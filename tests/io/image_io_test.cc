#include "nslslam/io/image_io.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_util.h"

namespace nsl::io {
namespace {

using test::ExpectErrorContaining;
using test::TempDir;

TEST(ImageIo, Gray8AndRgbRoundTrip) {
  TempDir dir;
  ImageU8 g(7, 5);
  for (size_t i = 0; i < g.size(); ++i) g.data()[i] = static_cast<uint8_t>(i * 7);
  WriteGray8(dir / "g.png", g);
  EXPECT_EQ(ReadGray8(dir / "g.png"), g);
  ImageRgb8 c(4, 3);
  for (size_t i = 0; i < c.size(); ++i)
    c.data()[i] = Rgb8{static_cast<uint8_t>(i), static_cast<uint8_t>(100 + i), 7};
  WriteRgb8(dir / "c.png", c);
  const ImageRgb8 back = ReadRgb8(dir / "c.png");
  EXPECT_EQ(back, c);  // channel order survives (RGB in memory, BGR inside OpenCV)
  EXPECT_EQ(back(1, 0).r, 1);
  EXPECT_EQ(back(1, 0).g, 101);
}

TEST(ImageIo, DepthRoundTripWithScale) {
  TempDir dir;
  DepthImage d(3, 2, 0.0f);
  d(0, 0) = 1.0f;
  d(1, 0) = 2.5002f;
  d(2, 0) = 13.107f;  // max representable at 5000/m is 13.107 m
  d(0, 1) = 20.0f;    // not representable -> 0
  d(1, 1) = std::nanf("");
  d(2, 1) = -1.0f;
  const size_t dropped = WriteDepthPng(dir / "d.png", d, 5000.0);
  EXPECT_EQ(dropped, 3u);
  const DepthImage r = ReadDepthPng(dir / "d.png", 5000.0);
  EXPECT_FLOAT_EQ(r(0, 0), 1.0f);
  EXPECT_NEAR(r(1, 0), 2.5002f, 1e-4);
  EXPECT_NEAR(r(2, 0), 13.107f, 1e-4);
  EXPECT_EQ(r(0, 1), 0.0f);
  EXPECT_EQ(r(1, 1), 0.0f);
  EXPECT_EQ(r(2, 1), 0.0f);
  EXPECT_EQ(QuantizeDepth(1.0f, 6553.5), 6554);
}

TEST(ImageIo, RejectsMissingTruncatedAndWrongFiles) {
  TempDir dir;
  ExpectErrorContaining([&] { ReadGray8(dir / "nope.png"); }, {"nope.png", "no such"});
  ImageU8 g(64, 64, 9);
  WriteGray8(dir / "g.png", g);
  // Truncate to half.
  const auto size = std::filesystem::file_size(dir / "g.png");
  std::filesystem::resize_file(dir / "g.png", size / 2);
  ExpectErrorContaining([&] { ReadGray8(dir / "g.png"); }, {"g.png", "truncated"});
  test::WriteText(dir / "junk.png", "this is not an image");
  ExpectErrorContaining([&] { ReadGray8(dir / "junk.png"); }, {"junk.png", "decode"});
  test::WriteText(dir / "empty.png", "");
  ExpectErrorContaining([&] { ReadGray8(dir / "empty.png"); }, {"empty.png", "empty"});
  // Wrong bit depth and channels.
  WriteGray8(dir / "g8.png", ImageU8(4, 4, 1));
  ExpectErrorContaining([&] { ReadGray16(dir / "g8.png"); }, {"g8.png", "16-bit"});
  ExpectErrorContaining([&] { ReadDepthPng(dir / "g8.png", 5000); }, {"g8.png", "16-bit"});
  WriteRgb8(dir / "c.png", ImageRgb8(4, 4));
  ExpectErrorContaining([&] { ReadGray8(dir / "c.png"); }, {"c.png", "single-channel"});
  EXPECT_EQ(ReadGray8(dir / "c.png", {}, true).width(), 4);
  // Wrong size.
  ExpectErrorContaining([&] { ReadGray8(dir / "g8.png", {5, 4}); }, {"g8.png", "4x4", "5x4"});
  // Bad scale, unwritable path.
  ExpectErrorContaining([&] { ReadDepthPng(dir / "g8.png", 0); }, {"scale"});
  ExpectErrorContaining([&] { WriteGray8(dir / "no/such/dir/x.png", g); }, {"x.png"});
}

}  // namespace
}  // namespace nsl::io
