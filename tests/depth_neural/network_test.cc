// The neural decoder's network: its kernels against naive twins and finite differences, its
// weights files, and its place behind the DepthDecoder interface. Tiny networks only.
#include "nslslam/depth_neural/network.h"

#include <gtest/gtest.h>

#include <fstream>
#include <vector>

#include "nslslam/core/error.h"
#include "nslslam/depth_neural/neural_decoder.h"
#include "nslslam/depth_neural/tensors.h"
#include "test_util.h"

namespace nsl::neural {
namespace {

using test::TempDir;

NetOptions Tiny(PriorUse prior = PriorUse::kNone) {
  NetOptions o;
  o.feature_channels = 8;
  o.context_channels = 8;
  o.hidden = 8;
  o.gru_levels = 2;
  o.corr_levels = 2;
  o.corr_radius = 3;
  o.iterations = 3;
  o.prior_width = 4;
  o.prior = prior;
  return o;
}

// Random dots (15 % of the pixels) blurred over 3x3: a texture that only matching can follow.
torch::Tensor RandomDots(std::vector<int64_t> sizes) {
  const torch::Tensor dots = (torch::rand(sizes) < 0.15).to(torch::kFloat32);
  return torch::nn::functional::avg_pool2d(
      dots, torch::nn::functional::AvgPool2dFuncOptions(3).stride(1).padding(1));
}

TEST(NeuralNet, CorrelationLookupMatchesItsNaiveTwin) {
  torch::manual_seed(3);
  const torch::Tensor left = torch::randn({2, 6, 3, 21});
  const torch::Tensor right = torch::randn({2, 6, 3, 21});
  // Fractional disparities, some reaching past the row's start (zero there).
  const torch::Tensor d = torch::rand({2, 1, 3, 21}) * 12.0 - 1.0;
  const CorrelationPyramid pyramid(left, right, 3, 2);
  const torch::Tensor fast = pyramid.Lookup(d);
  const torch::Tensor naive = NaiveCorrelationLookup(left, right, d, 3, 2);
  ASSERT_EQ(fast.sizes(), naive.sizes());
  EXPECT_EQ(fast.size(1), pyramid.channels());
  EXPECT_LT((fast.to(torch::kDouble) - naive).abs().max().item<double>(), 1e-5);
}

TEST(NeuralNet, CorrelationLookupGradientMatchesFiniteDifferences) {
  torch::manual_seed(4);
  const auto dbl = torch::TensorOptions().dtype(torch::kDouble);
  torch::Tensor left = torch::randn({1, 3, 2, 12}, dbl).requires_grad_(true);
  const torch::Tensor right = torch::randn({1, 3, 2, 12}, dbl);
  const torch::Tensor d = torch::rand({1, 1, 2, 12}, dbl) * 6.0 + 0.3;
  const torch::Tensor weights = torch::randn({1, 2 * 5, 2, 12}, dbl);
  auto loss = [&](const torch::Tensor& l) {
    return (CorrelationPyramid(l, right, 2, 2).Lookup(d) * weights).sum();
  };
  loss(left).backward();
  const torch::Tensor analytic = left.grad().clone();
  torch::NoGradGuard no_grad;
  const double h = 1e-6;
  double worst = 0;
  for (int64_t i = 0; i < left.numel(); i += 5) {
    torch::Tensor plus = left.detach().clone(), minus = left.detach().clone();
    plus.view(-1)[i] += h;
    minus.view(-1)[i] -= h;
    const double numeric = (loss(plus).item<double>() - loss(minus).item<double>()) / (2 * h);
    worst = std::max(worst, std::abs(numeric - analytic.view(-1)[i].item<double>()));
  }
  EXPECT_LT(worst, 1e-6);
}

TEST(NeuralNet, ConvexUpsamplingMixesTheThreeByThreeNeighbours) {
  torch::manual_seed(5);
  const torch::Tensor d = torch::rand({1, 1, 4, 5}) * 10;
  // A mask that puts all weight on the centre copies each coarse value into its f x f block.
  torch::Tensor mask = torch::full({1, 9, 4, 4, 4, 5}, -1e4);
  mask.index_put_({torch::indexing::Slice(), 4}, 0.0);
  const torch::Tensor up = ConvexUpsample(d, mask.view({1, 9 * 16, 4, 5}), 4);
  ASSERT_EQ(up.sizes(), (std::vector<int64_t>{1, 1, 16, 20}));
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 20; ++x)
      EXPECT_NEAR(up[0][0][y][x].item<float>(), 4 * d[0][0][y / 4][x / 4].item<float>(), 1e-4);
  // Equal weights average the neighbourhood (zero padded at the border).
  const torch::Tensor flat = ConvexUpsample(d, torch::zeros({1, 9 * 16, 4, 5}), 4);
  const float mean = d.index({0, 0, torch::indexing::Slice(0, 3), torch::indexing::Slice(0, 3)})
                         .mean()
                         .item<float>();
  EXPECT_NEAR(flat[0][0][4][4].item<float>(), 4 * mean, 1e-4);
}

TEST(NeuralNet, CorrelationPeaksAtTheTrueShift) {
  torch::manual_seed(21);
  const torch::Tensor left = RandomDots({1, 1, 16, 128});
  const torch::Tensor right = torch::roll(left, {-7}, {3});  // left(x) = right(x - 7)
  const CorrelationPyramid c(LocalContrast(left), LocalContrast(right), 1, 12);
  // Looked up around d = 0, the peak sits at offset -7, channel 12 - 7.
  const torch::Tensor arg = c.Lookup(torch::zeros({1, 1, 16, 128})).argmax(1);
  EXPECT_EQ(std::get<0>(torch::mode(arg.flatten())).item<int64_t>(), 5);
}

// Matching, not guessing: each pair is a random-dot image and its copy shifted by a random
// disparity, which nothing in the left image alone predicts, so a network whose output ignores
// the correlation stays at the disparities' spread (about 5 px). Without the instance
// normalisation of the encoders it did, at 1/4 and at 1/8 (and at 1/8 with it, after 200 steps).
TEST(NeuralNet, LearnsToMatchRandomShiftsOfADotPattern) {
  torch::manual_seed(21);
  NetOptions o = Tiny();
  o.downsample = 2;
  o.feature_channels = 16;
  o.hidden = 16;
  o.context_channels = 16;
  o.corr_radius = 4;
  o.iterations = 3;
  StereoNet net(o);
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(5e-4));
  const int64_t B = 4, H = 64, W = 128;
  auto pair = [&](torch::Tensor* left, torch::Tensor* right, torch::Tensor* d) {
    *left = RandomDots({B, 1, H, W});
    std::vector<torch::Tensor> r;
    *d = torch::randint(2, 24, {B}).to(torch::kFloat32);
    for (int64_t b = 0; b < B; ++b)
      r.push_back(torch::roll((*left)[b], {-d->index({b}).item<int64_t>()}, {2}));
    *right = torch::stack(r);
    *d = d->view({B, 1, 1, 1}).expand({B, 1, H, W});
  };
  // Beyond the largest shift, every pixel's match is inside the image.
  const torch::Tensor inside =
      (torch::arange(W).view({1, 1, 1, W}) >= 32).expand({B, 1, H, W}).to(torch::kFloat32);
  auto epe = [&](const NetOutput& out, const torch::Tensor& d) {
    return (((out.disparities.back() - d).abs() * inside).sum() / inside.sum()).item<double>();
  };
  torch::Tensor left, right, d;
  double first = 0;
  for (int step = 0; step < 300; ++step) {
    pair(&left, &right, &d);
    opt.zero_grad();
    const NetOutput out = net->forward(left, right);
    torch::Tensor loss = torch::zeros({});
    for (const auto& di : out.disparities) loss = loss + (di - d).abs().mean();
    if (step == 0) first = epe(out, d);
    loss.backward();
    opt.step();
  }
  torch::NoGradGuard no_grad;
  double last = 0;
  for (int k = 0; k < 3; ++k) {
    pair(&left, &right, &d);
    last += epe(net->forward(left, right), d) / 3;
  }
  EXPECT_LT(last, 1.5) << "first " << first;
  RecordProperty("epe_last", std::to_string(last));
}

TEST(NeuralNet, ArchitectureTextRoundTripsAndNamesBadKeys) {
  NetOptions o = Tiny(PriorUse::kPostHoc);
  o.corr_radius = 5;
  const NetOptions back = NetOptions::FromText(o.ToText());
  EXPECT_EQ(back.ToText(), o.ToText());
  EXPECT_EQ(back.prior, PriorUse::kPostHoc);
  try {
    NetOptions::FromText("hidden=8\nwidth=3\n");
    ADD_FAILURE() << "an unknown key was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("unknown architecture key 'width'"), std::string::npos);
  }
  EXPECT_THROW(NetOptions::FromText("hidden=x\n"), Error);
  EXPECT_THROW(NetOptions::FromText("gru_levels=4\n"), Error);
}

TEST(NeuralNet, WeightsRoundTripToTheSameOutput) {
  TempDir dir;
  for (int k = 0; k < 6; ++k) {
    const PriorUse prior = std::vector<PriorUse>{PriorUse::kNone, PriorUse::kContext,
                                                 PriorUse::kPostHoc}[static_cast<size_t>(k % 3)];
    NetOptions options = Tiny(prior);
    options.downsample = k < 3 ? 3 : 2;
    options.gru_levels = k == 5 ? 3 : 2;
    SCOPED_TRACE(options.ToText());
    torch::manual_seed(6);
    StereoNet net(options);
    const torch::Tensor left = torch::rand({1, 1, 64, 128}), right = torch::rand({1, 1, 64, 128});
    torch::NoGradGuard no_grad;
    const NetOutput a = net->forward(left, right);
    EXPECT_EQ(a.disparities.size(), prior == PriorUse::kPostHoc ? 4u : 3u);
    EXPECT_EQ(a.disparities.back().sizes(), left.sizes());
    EXPECT_EQ(a.confidence_logit.sizes(), left.sizes());
    SaveWeights(net, 17, dir / "w.pt");
    LoadedWeights w = LoadWeights(dir / "w.pt");
    EXPECT_EQ(w.step, 17);
    EXPECT_EQ(w.net->options().ToText(), net->options().ToText());
    const NetOutput b = w.net->forward(left, right);
    EXPECT_TRUE(torch::equal(a.disparities.back(), b.disparities.back()));
    EXPECT_TRUE(torch::equal(a.confidence_logit, b.confidence_logit));
    // Inference upsamples the last iteration only, to the same values.
    const NetOutput c = w.net->forward(left, right, 0, false);
    EXPECT_TRUE(torch::allclose(c.disparities.back(), a.disparities.back()));
  }
}

TEST(NeuralNet, UnreadableWeightsNameTheFile) {
  TempDir dir;
  test::WriteText(dir / "junk.pt", "not a weights file");
  for (const std::string& f : {dir / "junk.pt", dir / "missing.pt"}) {
    try {
      LoadWeights(f);
      ADD_FAILURE() << f << " was accepted";
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).rfind(f, 0), 0u) << e.what();
    }
  }
  // A LibTorch archive that is not ours.
  torch::serialize::OutputArchive a;
  a.write("x", torch::ones({2}));
  a.save_to(dir / "other.pt");
  try {
    LoadWeights(dir / "other.pt");
    ADD_FAILURE() << "an archive without architecture was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not an nslslam weights file"), std::string::npos)
        << e.what();
  }
}

TEST(NeuralNet, InputsMustBeMultiplesOfThirtyTwo) {
  StereoNet net(Tiny());
  torch::NoGradGuard no_grad;
  EXPECT_THROW(net->forward(torch::rand({1, 1, 64, 100}), torch::rand({1, 1, 64, 100})), Error);
}

TEST(NeuralTensors, ScalingKeepsDisparityInThePixelsOfTheScale) {
  ImageF32 d(8, 4, 0.0f);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x) d.row(y)[x] = 10.0f + static_cast<float>(x);
  const torch::Tensor half = ScaleDisparity(ToTensor(d), 0.5);
  ASSERT_EQ(half.sizes(), (std::vector<int64_t>{1, 1, 2, 4}));
  EXPECT_FLOAT_EQ(half[0][0][0][0].item<float>(), 5.0f);
  ImageU8 img(8, 4, 0);
  for (int x = 0; x < 8; x += 2) img.row(0)[x] = 255;
  const torch::Tensor area = ScaleImage(ToTensor(img), 0.5);
  EXPECT_NEAR(area[0][0][0][0].item<float>(), 0.25f, 1e-6);  // one of four pixels lit
  const torch::Tensor padded = PadToMultiple(torch::zeros({1, 1, 40, 70}), 32);
  EXPECT_EQ(padded.size(2), 64);
  EXPECT_EQ(padded.size(3), 96);
  ImageF32 back;
  FromTensor(half, &back);
  EXPECT_EQ(back.width(), 4);
  EXPECT_FLOAT_EQ(back.row(1)[3], half[0][0][1][3].item<float>());
}

// A wall at disparity 20 seen to the left border: its first 20 columns have no match, and the
// network's too-small disparities there (d <= x) must not be kept.
TEST(NeuralTensors, PixelsWhoseMatchFallsOffTheRightImageAreNotKept) {
  torch::Tensor d = torch::full({1, 1, 2, 100}, 20.0);
  for (int x = 0; x < 20; ++x) d.index_put_({0, 0, torch::indexing::Slice(), x}, 0.8 * x);
  const torch::Tensor keep = MatchInsideRightImage(d);
  for (int x = 0; x < 100; ++x) EXPECT_EQ(keep[0][0][1][x].item<bool>(), x >= 20) << x;
  // A nearer object further right than the window does not reach back.
  d.index_put_({0, 0, torch::indexing::Slice(), torch::indexing::Slice(60, 70)}, 55.0);
  EXPECT_TRUE(MatchInsideRightImage(d)[0][0][0][24].item<bool>());
  EXPECT_FALSE(MatchInsideRightImage(d)[0][0][0][54].item<bool>());  // 54 - 55 < 0
}

TEST(NeuralTensors, PixelsAtADepthEdgeAreNotKept) {
  torch::Tensor d = torch::full({1, 1, 5, 10}, 10.0);
  d.index_put_({0, 0, torch::indexing::Slice(), torch::indexing::Slice(5, 10)}, 30.0);
  d[0][0][0][0] = 10.5;  // a slope of 0.5 px is no edge
  const torch::Tensor keep = AwayFromEdges(d, 2.0);
  for (int x = 0; x < 10; ++x) EXPECT_EQ(keep[0][0][2][x].item<bool>(), x != 4 && x != 5) << x;
  EXPECT_TRUE(keep[0][0][0][0].item<bool>());
  EXPECT_TRUE(AwayFromEdges(d, 0.0).all().item<bool>());
}

}  // namespace
}  // namespace nsl::neural
