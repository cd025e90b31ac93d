#pragma once
// PFM (Portable Float Map) images, as used for disparity ground truth (Scene Flow, Middlebury).
//
// Layout: a text header of three whitespace-separated fields, then raw 32-bit floats:
//   "Pf" (1 channel) or "PF" (3 channels, interleaved RGB)
//   "<width> <height>"
//   "<scale>"      negative: little-endian data, positive: big-endian; |scale| is not used
// followed by exactly width*height*channels floats, rows stored BOTTOM TO TOP. In memory the
// images are top to bottom like every nsl::Image (row 0 is the top row).
//
// Values are returned exactly as stored, including +inf/NaN (Middlebury marks unknown
// disparity with +inf); mapping those to "invalid" is the caller's job.

#include <string>
#include <vector>

#include "nslslam/core/image.h"

namespace nsl::io {

// Reads a PFM file. For a 3-channel 'PF' file this returns channel 0 (use ReadPfmChannels for
// all three). Throws nsl::Error naming the file for a missing file, bad magic, bad dimensions or
// scale, truncated data or trailing bytes after the data.
ImageF32 ReadPfm(const std::string& path);
// Reads a PFM file as one image per channel: 1 for 'Pf', 3 (R, G, B) for 'PF'.
std::vector<ImageF32> ReadPfmChannels(const std::string& path);

// Writes a 1-channel 'Pf' file, little endian (scale -1). Throws nsl::Error for an empty image or
// a write failure.
void WritePfm(const std::string& path, const ImageF32& image);
// Writes 1 channel as 'Pf' or 3 same-sized channels as 'PF', little endian.
void WritePfmChannels(const std::string& path, const std::vector<ImageF32>& channels);

}  // namespace nsl::io
