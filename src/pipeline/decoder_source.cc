#include "nslslam/pipeline/decoder_source.h"

#include <string>
#include <utility>

#include "nslslam/core/error.h"
#include "nslslam/depth_neural/neural_decoder.h"

namespace nsl::pipeline {
namespace {

class DecoderSource : public DepthSource {
 public:
  DecoderSource(const std::string& name, const io::Sequence& seq,
                const depth::DepthOptions& options, ThreadPool& pool)
      : name_(name), seq_(seq), decoder_(depth::CreateDepthDecoder(name, options, pool)) {
    Require(seq.rig.has_ir(), seq.root, ": --depth ", name,
            " needs IR images (this sequence has mode 'none'; use --depth gt or sensor)");
    Require(seq.has(io::kIrLeft), seq.root, ": --depth ", name, " needs ir_left/");
    if (seq.rig.mode == SlMode::kStereo) {
      Require(seq.has(io::kIrRight), seq.root, ": --depth ", name,
              " needs ir_right/ in stereo mode");
    } else {
      Require(!seq.pattern.empty(), seq.root, ": --depth ", name, " needs pattern.png");
    }
  }
  std::string name() const override { return name_; }
  unsigned parts() const override {
    return io::kIrLeft | (seq_.rig.mode == SlMode::kStereo ? io::kIrRight : 0u);
  }
  DepthImage Depth(const io::Frame& frame) override {
    depth::DecoderInput in;
    in.rig = &seq_.rig;
    in.ir_left = &frame.ir_left;
    in.right = seq_.rig.mode == SlMode::kStereo ? &frame.ir_right : &seq_.pattern;
    Require(!frame.ir_left.empty() && !in.right->empty(), seq_.root, ": frame ", frame.index,
            " has no IR image to decode");
    decoder_->Decode(in, &result_);
    return result_.depth_rgb;
  }

 private:
  std::string name_;
  const io::Sequence& seq_;
  std::unique_ptr<depth::DepthDecoder> decoder_;
  depth::DecodeResult result_;
};

}  // namespace

void RegisterDecoderSources(DepthSourceRegistry* registry, const depth::DepthOptions& options) {
  const std::pair<const char*, const char*> decoders[] = {
      {"sgm", "semi-global matching of the IR images (module depth)"},
      {"neural",
       "the neural decoder with its monocular prior (module depth_neural; depth.neural.weights)"}};
  for (const auto& [name, help] : decoders) {
    registry->Register(
        name, help,
        [options, decoder = std::string(name)](const io::Sequence& seq, ThreadPool& pool) {
          return std::make_unique<DecoderSource>(decoder, seq, options, pool);
        });
  }
}

}  // namespace nsl::pipeline
