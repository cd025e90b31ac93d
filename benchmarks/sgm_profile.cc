// A fixed amount of SGM decoding for instruction counts (valgrind --tool=callgrind), on the frame
// bench_sgm uses (office0 frame 0, projector mode), one thread unless told otherwise:
//
//   valgrind --tool=callgrind --toggle-collect='nsl::depth::SgmMatcher::Match*'
//       build/bin/sgm_profile 424 2     (one command line: width 424 -> 64 disparities,
//                                        848 -> 128; frames; optional threads and kernel:
//                                        auto | avx512 | avx2 | sse2 | scalar)
//
// valgrind runs no AVX-512: under it, auto picks the avx2 kernels.
//
// One warm-up decode (buffers allocated) runs outside Match, so the collected counts are the
// steady state of `frames` decodes.

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "nslslam/depth/sgm.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/synthesizer.h"

int main(int argc, char** argv) {
  const int width = argc > 1 ? std::atoi(argv[1]) : 424;
  const int frames = argc > 2 ? std::atoi(argv[2]) : 2;
  const int threads = argc > 3 ? std::atoi(argv[3]) : 1;
  const std::string kernel = argc > 4 ? argv[4] : "auto";
  if (width < 64 || frames < 1 || threads < 1) {
    std::fprintf(stderr, "usage: sgm_profile [width] [frames] [threads] [kernel]\n");
    return 2;
  }
  nsl::ThreadPool pool(threads);
  const int height = width * 480 / 848;
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("nsl_bench_sgm_" + std::to_string(width)))
          .string();
  if (!std::filesystem::exists(dir + "/sequence.yaml")) {
    nsl::synth::SynthOptions o;
    o.preset = "office0";
    o.frames = 1;
    o.width = width;
    o.height = height;
    nsl::synth::Synthesize(o, dir, pool);
  }
  const nsl::io::Sequence seq = nsl::io::OpenSequence(dir);
  const nsl::ImageU8 left = seq.Load(0, nsl::io::kIrLeft).ir_left;
  const nsl::ImageU8& right = seq.pattern;
  nsl::depth::SgmMatcher m(nsl::depth::SgmOptions{}, pool, kernel);
  const nsl::depth::DisparityRange range{0, width >= 848 ? 128 : 64};
  nsl::depth::SgmResult r;
  m.Census(left, right);  // warm-up outside Match
  m.Aggregate(range, &r);
  m.PostProcess(range, &r);
  double ms = 0, sum = 0;
  for (int i = 0; i < frames; ++i) {
    m.Match(left, right, range, &r);
    ms += r.ms_census + r.ms_aggregate + r.ms_post;
  }
  for (float d : r.disparity.pixels()) sum += d;
  std::printf("%dx%d/%d, %s, %d thread(s), %d frame(s): %.2f ms per frame, disparity sum %.4f\n",
              width, height, range.count, m.kernel().c_str(), threads, frames, ms / frames, sum);
  return 0;
}
