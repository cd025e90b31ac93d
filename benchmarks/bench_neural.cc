// The neural decoder's network on 2 cores: inference at the default scale's 424x240 (the issue's
// bar: <= 0.5 s), at 848x480, and one training step (batch 4, 320x160 crops). Random weights:
// the time does not depend on them.
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include "nslslam/depth_neural/network.h"

namespace {

using nsl::neural::NetOptions;
using nsl::neural::StereoNet;

void BM_Inference(benchmark::State& state) {
  torch::set_num_threads(static_cast<int>(state.range(2)));
  torch::manual_seed(1);
  StereoNet net{NetOptions{}};
  net->eval();
  const int64_t w = state.range(0), h = state.range(1);
  const torch::Tensor left = torch::rand({1, 1, h, w}), right = torch::rand({1, 1, h, w});
  torch::InferenceMode guard;
  for (auto _ : state) benchmark::DoNotOptimize(net->forward(left, right, 0, false));
}
BENCHMARK(BM_Inference)
    ->Args({416, 256, 2})
    ->Args({416, 256, 1})
    ->Args({864, 480, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_TrainStep(benchmark::State& state) {
  torch::set_num_threads(2);
  torch::manual_seed(1);
  StereoNet net{NetOptions{}};
  torch::optim::AdamW opt(net->DecoderParameters(), torch::optim::AdamWOptions(1e-4));
  const int64_t b = state.range(0);
  const torch::Tensor left = torch::rand({b, 1, 160, 320}), right = torch::rand({b, 1, 160, 320});
  const torch::Tensor target = torch::rand({b, 1, 160, 320}) * 20;
  for (auto _ : state) {
    opt.zero_grad();
    const auto out = net->forward(left, right);
    torch::Tensor loss = torch::zeros({});
    for (const auto& d : out.disparities) loss = loss + (d - target).abs().mean();
    loss.backward();
    opt.step();
  }
}
BENCHMARK(BM_TrainStep)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
