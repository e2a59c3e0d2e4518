// One benchmark binary per SIMD backend (see CMakeLists.txt): machine limits,
// FK, then the reference MLP at each batch size, hot and cold, for upe and
// the peers this binary was built with, interleaved so that drift on the
// shared machine hits every implementation alike.
#include <cstdio>
#include <string>
#include <vector>

#include "common.hpp"

namespace {

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.1f", v);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;

  const bench::MachineLimits& m = bench::limits();
  benchmark::AddCustomContext("upe_limits_isa", m.isa);
  benchmark::AddCustomContext("upe_fma_peak_GFLOPs", fmt(m.fma_gflops));
  benchmark::AddCustomContext("upe_bf16_dot_peak_GFLOPs", fmt(m.dot_gflops));
  benchmark::AddCustomContext("upe_read_L2_512KiB_GBps", fmt(m.l2_gbps));
  benchmark::AddCustomContext("upe_read_L3_4MiB_GBps", fmt(m.l3_gbps));
  benchmark::AddCustomContext("upe_read_DRAM_64MiB_GBps", fmt(m.dram_gbps));
  benchmark::AddCustomContext("upe_read_cold_2MiB_GBps", fmt(m.cold_gbps));
  benchmark::AddCustomContext("upe_read_cold_4MiB_GBps", fmt(m.cold4_gbps));
  bench::register_machine_benchmarks();

  std::vector<bench::MlpImpl> impls;
  bench::add_upe_impls(impls);
#ifdef UPE_BENCH_EIGEN
  bench::add_eigen_impls(impls);
#endif
#ifdef UPE_BENCH_TORCH
  bench::add_torch_impls(impls);
#endif
  // Name/<impl>/batch:<n>/<hot|cold>; cold: a fixed count, each call after an
  // eviction, timed on this thread's CPU clock (the eviction itself is not timed).
  auto add = [&](const std::string& prefix, const bench::RefNet* net, int batch, bool cold) {
    for (const bench::MlpImpl& impl : impls) {
      const std::string name = prefix + impl.name + "/batch:" + std::to_string(batch) + (cold ? "/cold" : "/hot");
      auto run = impl.run;
      auto* b = benchmark::RegisterBenchmark(
          name.c_str(), [run, net, batch, cold](benchmark::State& state) { run(state, *net, batch, cold); });
      b->Unit(benchmark::kMicrosecond);
      if (cold) b->UseManualTime()->Iterations(batch == 1 ? 300 : 60);
    }
  };
  for (int batch : bench::kBatches)
    for (bool cold : {false, true})
      if (!cold || batch == 1 || batch == bench::kMaxBatch) add("MLP/", &bench::reference_net(), batch, cold);
  // Every stage of the shipped models, their trained weights, the same impls.
  std::string stage_error;
  const std::vector<bench::RefNet>& stages = bench::stage_nets(&stage_error);
  if (stages.empty()) std::fprintf(stderr, "upe_bench: stage benchmarks skipped: %s\n", stage_error.c_str());
  for (const bench::RefNet& net : stages)
    for (int batch : bench::kStageBatches)
      for (bool cold : {false, true}) add("Stage/" + net.name + "/", &net, batch, cold);

  bench::register_retarget_benchmarks();

  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
