// MLP kernels against a double-precision reference written here from the
// definition (y = act(W x + b)), over shapes that hit every tile and tail.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "upe/mlp/fixed_mlp.hpp"
#include "upe/mlp/mlp.hpp"
#include "upe/weights/half.hpp"

namespace {

struct RandomNet {
  std::vector<int> sizes;
  std::vector<std::vector<float>> w, b;         // f32 values
  std::vector<std::vector<std::uint16_t>> w16;  // 16-bit patterns when storage is 16-bit
  std::vector<upe::ActivationSpec> acts;
  upe::WeightStorage storage = upe::WeightStorage::f32;

  RandomNet(std::vector<int> s, upe::WeightStorage st, unsigned seed) : sizes(std::move(s)), storage(st) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> n01(0.0f, 1.0f);
    const upe::ActivationSpec choices[] = {{upe::Activation::relu, 0},   {upe::Activation::leaky_relu, 0.2f},
                                           {upe::Activation::tanh, 0},   {upe::Activation::silu, 0},
                                           {upe::Activation::elu, 1.0f}, {upe::Activation::sigmoid, 0}};
    for (std::size_t i = 0; i + 1 < sizes.size(); ++i) {
      const int in = sizes[i], out = sizes[i + 1];
      const float scale = 1.0f / std::sqrt(float(in));
      std::vector<float> wi(std::size_t(in) * std::size_t(out));
      std::vector<float> bi(static_cast<std::size_t>(out));
      std::vector<std::uint16_t> hi(wi.size());
      for (std::size_t e = 0; e < wi.size(); ++e) {
        wi[e] = n01(rng) * scale;
        if (st == upe::WeightStorage::f16) {
          hi[e] = upe::f32_to_f16(wi[e]);
          wi[e] = upe::f16_to_f32(hi[e]);  // the reference uses the stored values
        } else if (st == upe::WeightStorage::bf16 || st == upe::WeightStorage::bf16_dot) {
          hi[e] = upe::f32_to_bf16(wi[e]);
          wi[e] = upe::bf16_to_f32(hi[e]);
        }
      }
      for (float& v : bi) v = 0.1f * n01(rng);
      w.push_back(wi);
      w16.push_back(hi);
      b.push_back(bi);
      acts.push_back(i + 2 == sizes.size() ? upe::ActivationSpec{} : choices[(i + seed) % 6]);
    }
  }

  upe::Status build(upe::Mlp& mlp) const {
    std::vector<upe::DenseLayerSource> src;
    for (std::size_t i = 0; i < w.size(); ++i) {
      upe::DenseLayerSource l;
      l.in = sizes[i];
      l.out = sizes[i + 1];
      l.storage = storage;
      l.weights = storage == upe::WeightStorage::f32 ? static_cast<const void*>(w[i].data()) : w16[i].data();
      l.bias = b[i].data();
      l.activation = acts[i];
      src.push_back(l);
    }
    return upe::Mlp::create(src, mlp);
  }

  static double act(const upe::ActivationSpec& a, double v) {
    switch (a.kind) {
      case upe::Activation::linear:
        return v;
      case upe::Activation::relu:
        return v > 0 ? v : 0;
      case upe::Activation::leaky_relu:
        return v > 0 ? v : v * a.param;
      case upe::Activation::tanh:
        return std::tanh(v);
      case upe::Activation::sigmoid:
        return 1 / (1 + std::exp(-v));
      case upe::Activation::silu:
        return v / (1 + std::exp(-v));
      case upe::Activation::elu:
        return v > 0 ? v : a.param * std::expm1(v);
    }
    return v;
  }

  // bf16_dot: each layer's input rounded to bf16 first (as the kernel does).
  std::vector<double> reference(const float* x) const {
    std::vector<double> cur(x, x + sizes[0]);
    for (std::size_t i = 0; i < w.size(); ++i) {
      if (storage == upe::WeightStorage::bf16_dot)
        for (double& v : cur) v = double(upe::bf16_to_f32(upe::f32_to_bf16(float(v))));
      const int in = sizes[i], out = sizes[i + 1];
      std::vector<double> next(static_cast<std::size_t>(out));
      for (int o = 0; o < out; ++o) {
        double acc = b[i][std::size_t(o)];
        for (int k = 0; k < in; ++k)
          acc += double(w[i][std::size_t(o) * std::size_t(in) + std::size_t(k)]) * cur[std::size_t(k)];
        next[std::size_t(o)] = act(acts[i], acc);
      }
      cur = next;
    }
    return cur;
  }
};

double max_abs_error(const RandomNet& net, const upe::Mlp& mlp, int batch, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> x(std::size_t(batch) * std::size_t(net.sizes.front()));
  for (float& v : x) v = u(rng);
  std::vector<float> y(std::size_t(batch) * std::size_t(net.sizes.back()));
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(mlp, batch, ctx).is_ok());
  const upe::Status st = mlp.run(ctx, x, y, batch);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  double worst = 0;
  for (int s = 0; s < batch; ++s) {
    const std::vector<double> ref = net.reference(x.data() + std::size_t(s) * std::size_t(net.sizes.front()));
    for (std::size_t o = 0; o < ref.size(); ++o)
      worst = std::max(worst, std::abs(ref[o] - double(y[std::size_t(s) * ref.size() + o])));
  }
  return worst;
}

}  // namespace

TEST_CASE("mlp: every backend shape and batch tail matches the float64 reference") {
  MESSAGE("backend: " << std::string(upe::Mlp::backend_name()));
  const std::vector<std::vector<int>> shapes = {{12, 16, 16, 5}, {7, 1}, {96, 130, 67, 192}, {33, 64, 200, 3}};
  for (upe::WeightStorage st : {upe::WeightStorage::f32, upe::WeightStorage::f16, upe::WeightStorage::bf16}) {
    for (std::size_t si = 0; si < shapes.size(); ++si) {
      RandomNet net(shapes[si], st, unsigned(si * 7 + 1));
      upe::Mlp mlp;
      REQUIRE(net.build(mlp).is_ok());
      CHECK(mlp.storage() == st);
      for (int batch : {1, 2, 3, 5, 6, 7, 13, 64}) {
        // Only float32 accumulation-order differences remain (weights are the stored 16-bit values).
        const double err = max_abs_error(net, mlp, batch, unsigned(batch));
        CAPTURE(upe::storage_name(st));
        CAPTURE(si);
        CAPTURE(batch);
        CHECK(err < 1e-5);
      }
    }
  }
}

TEST_CASE("mlp: fixed-size variant equals the dynamic one and checks shapes") {
  RandomNet net({12, 16, 16, 5}, upe::WeightStorage::f32, 3);
  upe::Mlp dyn, dyn2;
  REQUIRE(net.build(dyn).is_ok());
  REQUIRE(net.build(dyn2).is_ok());
  upe::FixedMlp<12, 16, 16, 5> fixed;
  REQUIRE(upe::FixedMlp<12, 16, 16, 5>::from_mlp(std::move(dyn2), fixed).is_ok());
  std::vector<float> x(3 * 12);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = std::sin(float(i));
  std::vector<float> y_dyn(15), y_fixed(15);
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(dyn, 3, ctx).is_ok());
  REQUIRE(dyn.run(ctx, x, y_dyn, 3).is_ok());
  static upe::FixedMlp<12, 16, 16, 5>::Context<4> fctx;
  REQUIRE(fixed.run(fctx, x, y_fixed, 3).is_ok());
  for (std::size_t i = 0; i < 15; ++i) CHECK(y_fixed[i] == y_dyn[i]);
  // A batch larger than the fixed context holds is refused before anything runs.
  std::vector<float> x5(5 * 12, 0.25f), y5(5 * 5);
  CHECK(fixed.run(fctx, x5, y5, 5).code() == upe::ErrorCode::size_mismatch);

  upe::Mlp wrong;
  REQUIRE(net.build(wrong).is_ok());
  upe::FixedMlp<12, 16, 17, 5> mismatched;
  CHECK(upe::FixedMlp<12, 16, 17, 5>::from_mlp(std::move(wrong), mismatched).code() == upe::ErrorCode::shape_mismatch);
}

TEST_CASE("mlp: bad shapes, values and buffers are errors") {
  RandomNet net({4, 8, 2}, upe::WeightStorage::f32, 5);
  upe::Mlp mlp;
  REQUIRE(net.build(mlp).is_ok());
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(mlp, 2, ctx).is_ok());
  std::vector<float> x(8, 0.5f), y(4);
  SUBCASE("wrong input size") {
    CHECK(mlp.run(ctx, upe::Span<const float>(x.data(), 7), y, 2).code() == upe::ErrorCode::size_mismatch);
  }
  SUBCASE("batch larger than the context") {
    std::vector<float> x3(12), y3(6);
    CHECK(mlp.run(ctx, x3, y3, 3).code() == upe::ErrorCode::size_mismatch);
  }
  SUBCASE("NaN input") {
    x[3] = std::nanf("");
    CHECK(mlp.run(ctx, x, y, 2).code() == upe::ErrorCode::non_finite);
  }
  SUBCASE("layers that do not chain") {
    RandomNet bad = net;
    bad.sizes = {4, 8, 2};
    std::vector<upe::DenseLayerSource> src(2);
    src[0] = {4, 8, upe::WeightStorage::f32, bad.w[0].data(), bad.b[0].data(), {}};
    src[1] = {9, 2, upe::WeightStorage::f32, bad.w[1].data(), bad.b[1].data(), {}};
    upe::Mlp m;
    CHECK(upe::Mlp::create(src, m).code() == upe::ErrorCode::shape_mismatch);
  }
  SUBCASE("non-finite weight") {
    RandomNet bad = net;
    bad.w[1][3] = INFINITY;
    upe::Mlp m;
    CHECK(bad.build(m).code() == upe::ErrorCode::non_finite);
  }
  SUBCASE("empty model") {
    upe::Mlp empty;
    CHECK(empty.run(ctx, x, y, 2).code() == upe::ErrorCode::invalid_argument);
  }
}

TEST_CASE("mlp: bf16_dot (bf16 inputs, pairwise dot products) matches its float64 definition") {
#if defined(UPE_KERNELS_HAVE_BF16_DOT)
  const char* how = " with vdpbf16ps";
#else
  const char* how = " (emulated on the f32 kernel)";
#endif
  MESSAGE("backend: " << std::string(upe::Mlp::backend_name()) << std::string(how));
  // One layer: the rounded input is the same bits on both sides, so only f32
  // summation order remains. Every shape (odd inputs: the zero partner) and tail.
  for (const std::vector<int>& shape : std::vector<std::vector<int>>{{12, 16}, {7, 1}, {96, 130}, {33, 200}, {1, 64}}) {
    RandomNet net(shape, upe::WeightStorage::bf16_dot, 3);
    upe::Mlp mlp;
    REQUIRE(net.build(mlp).is_ok());
    CHECK(mlp.storage() == upe::WeightStorage::bf16_dot);
    for (int batch : {1, 2, 3, 5, 6, 7, 13, 64}) {
      CAPTURE(shape[0]);
      CAPTURE(batch);
      CHECK(max_abs_error(net, mlp, batch, unsigned(batch)) < 1e-5);
    }
  }
  // Several layers: a hidden value next to a bf16 rounding boundary may round
  // the other way (one bf16 step, 2^-8 relative) in f32 than in float64.
  for (const std::vector<int>& shape : std::vector<std::vector<int>>{{96, 130, 67, 192}, {33, 64, 200, 3}}) {
    RandomNet net(shape, upe::WeightStorage::bf16_dot, 5);
    upe::Mlp mlp;
    REQUIRE(net.build(mlp).is_ok());
    for (int batch : {1, 7, 64}) {
      const double err = max_abs_error(net, mlp, batch, unsigned(batch));
      CAPTURE(batch);
      MESSAGE("bf16_dot " << shape[0] << "-..-" << shape.back() << " batch " << batch << ": max abs error " << err);
      CHECK(err < 2e-3);
    }
  }
}
