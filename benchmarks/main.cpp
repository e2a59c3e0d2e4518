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
  for (int batch : bench::kBatches)
    for (bool cold : {false, true}) {
      if (cold && batch != 1 && batch != bench::kMaxBatch) continue;
      for (const bench::MlpImpl& impl : impls) {
        const std::string name = "MLP/" + impl.name + "/batch:" + std::to_string(batch) + (cold ? "/cold" : "/hot");
        auto run = impl.run;
        auto* b = benchmark::RegisterBenchmark(
            name.c_str(), [run, batch, cold](benchmark::State& state) { run(state, batch, cold); });
        b->Unit(benchmark::kMicrosecond);
        // Cold: a fixed count, each call after an eviction, timed on this
        // thread's CPU clock (the eviction itself is not timed).
        if (cold) b->UseManualTime()->Iterations(batch == 1 ? 300 : 60);
      }
    }

  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
