// Inputs that crashed the fuzz targets (fuzz/, scripts/fuzz.sh) by allocating what a corrupt
// header declared: each must now be refused with nsl::Error naming the file and the field.

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"
#include "test_util.h"

namespace nsl::io {
namespace {

using test::ExpectErrorContaining;
using test::TempDir;
using test::WriteText;

// fuzz_sequence_yaml: a num_frames of almost 10^9 with one frame on disk made the reader allocate
// the frame list for all of them (1.6 TB).
TEST(FuzzRegression, SequenceYamlHugeNumFramesFailsOnTheFirstMissingFrame) {
  TempDir dir;
  std::filesystem::create_directories(dir / "rgb");
  WriteRgb8(dir / "rgb/000000.png", ImageRgb8(4, 3));
  WriteText(dir / "sequence.yaml",
            "format: nslslam-sl\nversion: 1\nmode: none\nnum_frames: 999999999\nfps: 30\n"
            "depth_scale: 5000\nrgb: {width: 4, height: 3, fx: 50, fy: 50, cx: 1.5, cy: 1}\n");
  ExpectErrorContaining([&] { OpenSequence(dir.str()); },
                        {"000001.png", "missing", "declares 999999999 frames"});
}

// fuzz_png_depth: OpenCV decodes every format it knows and allocates the size a header declares
// before reading any pixel (a 19-byte PPM header asked for 2.7 GB).
TEST(FuzzRegression, ImageOtherThanPngOrJpegIsRefused) {
  TempDir dir;
  WriteText(dir / "big.png", "P6\n30000 30000\n255\n");
  ExpectErrorContaining([&] { ReadRgb8(dir / "big.png"); }, {"big.png", "not a PNG or JPEG"});
  ExpectErrorContaining([&] { ReadDepthPng(dir / "big.png", 1000.0); }, {"not a PNG or JPEG"});
}

TEST(FuzzRegression, ImageHeaderSizeIsCheckedBeforeDecoding) {
  TempDir dir;
  // PNG signature, IHDR of 100000 x 100000 16-bit grey (its CRC is never reached), IEND.
  const std::string png(
      "\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR\0\x01\x86\xa0\0\x01\x86\xa0\x10\0\0\0\0"
      "\0\0\0\0\0\0\0\0IEND\xae\x42\x60\x82",
      45);
  WriteText(dir / "huge.png", png);
  ExpectErrorContaining([&] { ReadDepthPng(dir / "huge.png", 1000.0); },
                        {"huge.png", "100000x100000", "pixels"});
  // SOI, an APP0 segment to skip, then a baseline frame header of 60000 x 40000.
  const std::string jpeg(
      "\xff\xd8\xff\xe0\0\x04JF\xff\xc0\0\x0b\x08\x9c\x40\xea\x60\x01\x01\x11\0"
      "\xff\xd9",
      23);
  WriteText(dir / "huge.jpg", jpeg);
  ExpectErrorContaining([&] { ReadRgb8(dir / "huge.jpg"); }, {"huge.jpg", "60000x40000"});
  WriteText(dir / "bad.jpg", std::string("\xff\xd8\xff\xd9", 4));
  ExpectErrorContaining([&] { ReadRgb8(dir / "bad.jpg"); }, {"bad.jpg", "no frame header"});
}

TEST(FuzzRegression, SmallJpegStillReads) {
  TempDir dir;
  WriteRgb8(dir / "c.jpg", ImageRgb8(5, 3, Rgb8{200, 100, 50}));
  const ImageRgb8 back = ReadRgb8(dir / "c.jpg", {5, 3});
  EXPECT_NEAR(back(2, 1).r, 200, 8);
}

}  // namespace
}  // namespace nsl::io
