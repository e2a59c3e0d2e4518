// upe's MLP on a reference network (the MLP or a shipped model's
// stage), for each weight storage, with the dense backend this binary was
// built for (the label and name say which).
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "common.hpp"
#include "upe/mlp/mlp.hpp"

namespace bench {
namespace {

const upe::Mlp& upe_model(const RefNet& net, upe::WeightStorage storage) {
  static std::map<std::pair<const RefNet*, int>, std::unique_ptr<upe::Mlp>> cache;
  const auto key = std::make_pair(&net, int(storage));
  auto it = cache.find(key);
  if (it != cache.end()) return *it->second;
  std::vector<upe::DenseLayerSource> src;
  for (const RefLayer& l : net.layers) {
    const void* w = storage == upe::WeightStorage::f32   ? static_cast<const void*>(l.w.data())
                    : storage == upe::WeightStorage::f16 ? static_cast<const void*>(l.f16.data())
                                                         : static_cast<const void*>(l.bf16.data());  // bf16, bf16_dot
    src.push_back({l.in, l.out, storage, w, l.bias.data(), l.act});
  }
  auto mlp = std::make_unique<upe::Mlp>();
  if (!upe::Mlp::create(src, *mlp)) std::abort();
  return *cache.emplace(key, std::move(mlp)).first->second;
}

void run_upe(benchmark::State& state, const RefNet& net, upe::WeightStorage storage, int batch, bool cold) {
  const upe::Mlp& mlp = upe_model(net, storage);
  upe::MlpContext ctx;
  if (!upe::MlpContext::create(mlp, batch, ctx)) {
    state.SkipWithError("MlpContext::create failed");
    return;
  }
  const std::vector<float>& x = input(net, batch);
  std::vector<float> y(std::size_t(batch) * std::size_t(net.output_size()));
  if (!mlp.run(ctx, x, y, batch)) {
    state.SkipWithError("Mlp::run failed");
    return;
  }
  if (!check_output(state, y.data(), net, storage, batch)) return;
  bool ok = true;
  timed_loop(state, cold, [&] {
    ok &= bool(mlp.run(ctx, x, y, batch));
    benchmark::DoNotOptimize(y.data());
  });
  if (!ok) state.SkipWithError("Mlp::run failed");
    // bf16_dot's compute roofline is the dot-product peak where the instruction
    // exists (elsewhere it runs on the FMA kernel).
#if defined(UPE_KERNELS_HAVE_BF16_DOT)
  const double peak = storage == upe::WeightStorage::bf16_dot ? limits().dot_gflops : 0.0;
#else
  const double peak = 0.0;
#endif
  set_mlp_counters(state, net, batch, double(mlp.packed_weight_bytes()), cold,
                   std::string("upe ") + upe::Mlp::backend_name() + " " + upe::storage_name(storage), peak);
}

}  // namespace

const std::vector<float>& upe_f32_output(const RefNet& net, int batch) {
  static std::map<std::pair<const RefNet*, int>, std::vector<float>> cache;
  const auto key = std::make_pair(&net, batch);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  const upe::Mlp& mlp = upe_model(net, upe::WeightStorage::f32);
  upe::MlpContext ctx;
  std::vector<float> y(std::size_t(batch) * std::size_t(net.output_size()));
  if (!upe::MlpContext::create(mlp, batch, ctx) || !mlp.run(ctx, input(net, batch), y, batch)) std::abort();
  return cache.emplace(key, std::move(y)).first->second;
}

void add_upe_impls(std::vector<MlpImpl>& impls) {
  for (upe::WeightStorage s :
       {upe::WeightStorage::f32, upe::WeightStorage::f16, upe::WeightStorage::bf16, upe::WeightStorage::bf16_dot})
    impls.push_back({std::string("upe-") + upe::Mlp::backend_name() + "-" + upe::storage_name(s),
                     [s](benchmark::State& state, const RefNet& net, int batch, bool cold) {
                       run_upe(state, net, s, batch, cold);
                     }});
}

}  // namespace bench
