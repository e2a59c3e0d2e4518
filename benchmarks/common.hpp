// Shared pieces of the benchmark binaries: the reference MLP and its inputs,
// a double-precision reference every implementation is checked against, the
// machine limits (FMA peak, read bandwidth) the roofline counters divide by,
// cache eviction for the cold cases, and the counters every MLP case reports.
#pragma once

#include <benchmark/benchmark.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "upe/mlp/activation.hpp"
#include "upe/mlp/storage.hpp"

namespace bench {

// The MLP of issue 5: 96 -> 512 -> 512 -> 512 -> 512 -> 192, ReLU between layers.
inline constexpr int kSizes[] = {96, 512, 512, 512, 512, 192};
inline constexpr int kLayers = 5;
inline constexpr int kBatches[] = {1, 4, 16, 64};
inline constexpr int kStageBatches[] = {1, 64};
inline constexpr int kMaxBatch = 64;

struct RefLayer {
  int in = 0;
  int out = 0;
  upe::ActivationSpec act;
  std::vector<float> w;             // [out][in] row-major, as nn.Linear stores it
  std::vector<float> bias;          // [out]
  std::vector<std::uint16_t> f16;   // w rounded to binary16 (bit patterns)
  std::vector<std::uint16_t> bf16;  // w rounded to bfloat16 (bit patterns)
};

// One network every implementation in the binary runs, from one in-memory
// copy of its f32 weights (rounded to f16 / bf16 for upe's 16-bit cases).
struct RefNet {
  std::string name;  // "mlp" (the reference) or a shipped model's stage
  std::vector<RefLayer> layers;
  [[nodiscard]] int input_size() const { return layers.front().in; }
  [[nodiscard]] int output_size() const { return layers.back().out; }
  [[nodiscard]] std::size_t macs_per_sample() const;
  [[nodiscard]] double flops_per_sample() const { return 2.0 * double(macs_per_sample()); }
};

// The MLP (seeded weights, so every binary and run gets the same numbers).
const RefNet& reference_net();
// The MLPs of the shipped models' stages with their trained f32 weights
// (models/core.upew: encoder, offset_decoder, offset_proj, pose_decoder;
// models/m21.upew: f, g, ik). Empty, with `error` set, when models/ is missing.
const std::vector<RefNet>& stage_nets(std::string* error = nullptr);
// batch * input_size floats in [-1, 1] (the networks' inputs are normalised),
// sample-major; the first samples of a larger batch equal a smaller batch's.
const std::vector<float>& input(const RefNet& net, int batch);
// batch * output_size: the network in double precision on the weights as
// `storage` rounds them (f32 for the peers).
const std::vector<double>& reference(const RefNet& net, upe::WeightStorage storage, int batch);
// Largest |got - ref| / max(1, |ref|); a case is accepted below kTolerance.
inline constexpr double kTolerance = 1e-4;
// bf16_dot rounds every hidden value to bf16: where the f32 and float64 values
// straddle a rounding boundary they round one bf16 step (2^-8 relative) apart,
// and that difference propagates (measured up to 2.8e-3 on the MLP).
inline constexpr double kToleranceBf16Dot = 1e-2;
double max_error(const float* got, const std::vector<double>& ref);
// Sets SkipWithError and returns false when `got` does not match.
bool check_output(benchmark::State& state, const float* got, const RefNet& net, upe::WeightStorage storage, int batch);
// upe's own f32 output (this binary's backend) for `batch` samples.
const std::vector<float>& upe_f32_output(const RefNet& net, int batch);
// For the peers: `got` must match both the double reference and upe's f32
// output within kTolerance.
bool check_peer_output(benchmark::State& state, const float* got, const RefNet& net, int batch);

// Machine limits, measured once per process (best of several timed runs) with
// the widest FMA / load this binary's ISA flags allow.
struct MachineLimits {
  const char* isa = "";     // "avx512", "avx2+fma", "neon", "scalar"
  double fma_gflops = 0;    // single-core fp32 FMA peak, register-only loop
  double dot_gflops = 0;    // single-core vdpbf16ps peak (2 flops per bf16 pair), 0 without AVX512-BF16
  double l2_gbps = 0;       // read bandwidth, kL2Bytes buffer
  double l3_gbps = 0;       // read bandwidth, kL3Bytes buffer
  double dram_gbps = 0;     // read bandwidth, kDramBytes buffer
  double cold_gbps = 0;     // read bandwidth, one kColdBytes pass just after evict_caches() (median)
  double cold4_gbps = 0;    // the same for a 2 * kColdBytes buffer (the f32 weights' size)
  std::size_t l2_size = 0;  // L2 capacity the roofline assumes (sysconf, 1 MiB if unknown)
};
inline constexpr std::size_t kL2Bytes = std::size_t(512) << 10;   // fits the 1 MiB L2 with room to spare
inline constexpr std::size_t kL3Bytes = std::size_t(4) << 20;     // beyond L2, well inside one L3 slice
inline constexpr std::size_t kDramBytes = std::size_t(64) << 20;  // beyond the (32 MiB per CCD) L3
inline constexpr std::size_t kColdBytes = std::size_t(2) << 20;   // about the 16-bit weights' size
inline constexpr std::size_t kL3Limit = std::size_t(16) << 20;    // weights up to this are "in L3" when hot
const MachineLimits& limits();
double measure_fma_gflops(double seconds);
double measure_dot_gflops(double seconds);
double measure_read_gbps(std::size_t bytes, double seconds);
double measure_cold_read_gbps(std::size_t bytes, int trials);
void register_machine_benchmarks();
void register_retarget_benchmarks();

// Writes over a buffer larger than the last-level cache (64 MiB, or
// UPE_BENCH_EVICT_MB) with ordinary read-modify-write stores.
void evict_caches();

// One implementation of an MLP: run(state, net, batch, cold) sets up, checks
// the output once, runs the timed loop and sets the counters.
struct MlpImpl {
  std::string name;  // e.g. "upe-avx512-f16", "eigen-avx512-f32", "torch-f32"
  std::function<void(benchmark::State&, const RefNet&, int, bool)> run;
};
// For the peers, which implement relu, silu and linear: false (and
// SkipWithError) for a network with another activation.
bool peer_supports(benchmark::State& state, const RefNet& net);
void add_upe_impls(std::vector<MlpImpl>& impls);
void add_eigen_impls(std::vector<MlpImpl>& impls);
void add_torch_impls(std::vector<MlpImpl>& impls);

// The timed loop: hot runs `f` back to back; cold evicts the caches before
// every call with the clock stopped (manual time).
void timed_loop(benchmark::State& state, bool cold, const std::function<void()>& f);
// The counters of an MLP case: us_per_sample, GFLOPs, GBps (weight bytes read
// per second), bound_us (the roofline time per sample), roofline (bound /
// measured, 1 = at the machine's limit), x_bound (measured / bound).
// peak_gflops: the compute roofline (0: the f32 FMA peak; bf16_dot: dot_gflops).
void set_mlp_counters(benchmark::State& state, const RefNet& net, int batch, double weight_bytes, bool cold,
                      const std::string& label, double peak_gflops = 0.0);

}  // namespace bench
