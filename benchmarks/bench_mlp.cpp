// The reference MLP 96 -> 512 -> 512 -> 512 -> 512 -> 192 (936k parameters)
// at batch 1 (weight-read bound) and 64 (FMA bound), per weight storage.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <random>
#include <vector>

#include "upe/mlp/mlp.hpp"
#include "upe/weights/half.hpp"

namespace {

constexpr int kSizes[] = {96, 512, 512, 512, 512, 192};
constexpr int kLayers = 5;

upe::Mlp make_mlp(upe::WeightStorage storage) {
  std::mt19937 rng(42);
  std::normal_distribution<float> n01(0.0f, 0.05f);
  static std::vector<std::vector<float>> w32(kLayers), bias(kLayers);
  static std::vector<std::vector<std::uint16_t>> w16(kLayers);
  std::vector<upe::DenseLayerSource> src(kLayers);
  for (int i = 0; i < kLayers; ++i) {
    const std::size_t n = std::size_t(kSizes[i]) * std::size_t(kSizes[i + 1]);
    w32[i].resize(n);
    w16[i].resize(n);
    bias[i].assign(std::size_t(kSizes[i + 1]), 0.01f);
    for (std::size_t e = 0; e < n; ++e) {
      w32[i][e] = n01(rng);
      w16[i][e] = storage == upe::WeightStorage::f16 ? upe::f32_to_f16(w32[i][e]) : upe::f32_to_bf16(w32[i][e]);
    }
    src[std::size_t(i)] = {
        kSizes[i],      kSizes[i + 1],
        storage,        storage == upe::WeightStorage::f32 ? static_cast<const void*>(w32[i].data()) : w16[i].data(),
        bias[i].data(), {i + 1 < kLayers ? upe::Activation::relu : upe::Activation::linear, 0.0f}};
  }
  upe::Mlp mlp;
  if (!upe::Mlp::create(src, mlp)) std::abort();
  return mlp;
}

void BM_Mlp(benchmark::State& state) {
  const auto storage = static_cast<upe::WeightStorage>(state.range(0));
  const int batch = static_cast<int>(state.range(1));
  const upe::Mlp mlp = make_mlp(storage);
  upe::MlpContext ctx;
  if (!upe::MlpContext::create(mlp, batch, ctx)) std::abort();
  std::vector<float> x(std::size_t(batch) * 96, 0.5f), y(std::size_t(batch) * 192);
  for (auto _ : state) {
    if (!mlp.run(ctx, x, y, batch)) state.SkipWithError("run failed");
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  const double samples = double(state.iterations()) * batch;
  state.counters["us_per_sample"] =
      benchmark::Counter(samples * 1e-6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["GFLOPs"] =
      benchmark::Counter(samples * 2.0 * double(mlp.macs_per_sample()) * 1e-9, benchmark::Counter::kIsRate);
  state.counters["weight_GBps"] = benchmark::Counter(
      double(state.iterations()) * double(mlp.packed_weight_bytes()) * 1e-9, benchmark::Counter::kIsRate);
  state.SetLabel(std::string(upe::Mlp::backend_name()) + "/" + upe::storage_name(storage));
}

}  // namespace

BENCHMARK(BM_Mlp)
    ->ArgNames({"storage", "batch"})
    ->ArgsProduct({{int(upe::WeightStorage::f32), int(upe::WeightStorage::f16), int(upe::WeightStorage::bf16)},
                   {1, 64}})
    ->Unit(benchmark::kMicrosecond);
