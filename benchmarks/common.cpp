#include "common.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <tuple>
#include <utility>

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#elif defined(__aarch64__) && defined(__ARM_NEON)
#include <arm_neon.h>
#endif
#include <time.h>
#include <unistd.h>

#include "upe/aligned_buffer.hpp"
#include "upe/weights/half.hpp"
#include "upe/weights/mlp_layout.hpp"
#include "upe/weights/read_file.hpp"
#include "upe/weights/weights_file.hpp"

namespace bench {

// The clock Google Benchmark's default (CPU) time uses for one thread, so hot
// and cold numbers are in the same unit and time lost to other processes on
// this shared machine counts in neither.
namespace {
double thread_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

}  // namespace

namespace {

void round_weights(RefLayer& l) {
  l.f16.resize(l.w.size());
  l.bf16.resize(l.w.size());
  for (std::size_t e = 0; e < l.w.size(); ++e) {
    l.f16[e] = upe::f32_to_f16(l.w[e]);
    l.bf16[e] = upe::f32_to_bf16(l.w[e]);
  }
}

// Network `name` of a weights file, its weights as f32.
bool load_net(const upe::WeightsFile& file, const char* name, RefNet& out, std::string& error) {
  upe::MlpLayout layout;
  if (upe::Status st = upe::check_mlp_chain(file, name, layout); !st) {
    error = st.message();
    return false;
  }
  out.name = name;
  for (const upe::MlpLayerLayout& ll : layout.layers) {
    RefLayer l;
    l.in = int(ll.in);
    l.out = int(ll.out);
    l.act = ll.activation;
    l.w.resize(ll.in * ll.out);
    l.bias.resize(ll.out);
    if (!upe::tensor_to_f32(*ll.weight, l.w) || !upe::tensor_to_f32(*ll.bias, l.bias)) {
      error = std::string("cannot read the weights of ") + name;
      return false;
    }
    round_weights(l);
    out.layers.push_back(std::move(l));
  }
  return true;
}

double activate(const upe::ActivationSpec& a, double v) {
  switch (a.kind) {
    case upe::Activation::linear:
      return v;
    case upe::Activation::relu:
      return v < 0 ? 0 : v;
    case upe::Activation::leaky_relu:
      return v < 0 ? v * a.param : v;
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

}  // namespace

std::size_t RefNet::macs_per_sample() const {
  std::size_t m = 0;
  for (const RefLayer& l : layers) m += std::size_t(l.in) * std::size_t(l.out);
  return m;
}

const RefNet& reference_net() {
  static const RefNet net = [] {
    std::mt19937 rng(42);
    RefNet n;
    n.name = "mlp";
    n.layers.resize(kLayers);
    for (int i = 0; i < kLayers; ++i) {
      RefLayer& l = n.layers[std::size_t(i)];
      l.in = kSizes[i];
      l.out = kSizes[i + 1];
      l.act = {i + 1 < kLayers ? upe::Activation::relu : upe::Activation::linear, 0.0f};
      // He-style scale keeps activations O(1) through the ReLU stack.
      std::normal_distribution<float> w(0.0f, std::sqrt(2.0f / float(l.in)));
      std::uniform_real_distribution<float> b(-0.1f, 0.1f);
      l.w.resize(std::size_t(l.in) * std::size_t(l.out));
      for (float& v : l.w) v = w(rng);
      round_weights(l);
      l.bias.resize(std::size_t(l.out));
      for (float& v : l.bias) v = b(rng);
    }
    return n;
  }();
  return net;
}

const std::vector<RefNet>& stage_nets(std::string* error) {
  static std::string load_error;
  static const std::vector<RefNet> nets = [] {
    std::vector<RefNet> out;
    const std::string dir = std::string(UPE_BENCH_DATA_DIR) + "/../../models/";
    const std::pair<const char*, std::vector<const char*>> files[] = {
        {"core.upew", {"encoder", "offset_decoder", "offset_proj", "pose_decoder"}}, {"m21.upew", {"f", "g", "ik"}}};
    for (const auto& [file, names] : files) {
      std::vector<std::uint8_t> bytes;
      upe::WeightsFile wf;
      upe::Status st = upe::read_file_bytes((dir + file).c_str(), bytes);
      if (st) st = upe::WeightsFile::parse(bytes, wf);
      if (!st) {
        load_error = dir + file + ": " + st.message();
        return std::vector<RefNet>();
      }
      for (const char* n : names) {
        RefNet net;
        if (!load_net(wf, n, net, load_error)) return std::vector<RefNet>();
        out.push_back(std::move(net));
      }
    }
    return out;
  }();
  if (error != nullptr) *error = load_error;
  return nets;
}

const std::vector<float>& input(const RefNet& net, int batch) {
  static std::map<std::pair<const RefNet*, int>, std::vector<float>> cache;
  const auto key = std::make_pair(&net, batch);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> v(std::size_t(batch) * std::size_t(net.input_size()));
  for (float& x : v) x = u(rng);
  return cache.emplace(key, std::move(v)).first->second;
}

const std::vector<double>& reference(const RefNet& net, upe::WeightStorage storage, int batch) {
  static std::map<std::tuple<const RefNet*, int, int>, std::vector<double>> cache;
  const auto key = std::make_tuple(&net, int(storage), batch);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  const std::vector<float>& x = input(net, batch);
  const std::size_t in = std::size_t(net.input_size()), no = std::size_t(net.output_size());
  std::vector<double> out(std::size_t(batch) * no);
  std::vector<double> a, b;
  for (int s = 0; s < batch; ++s) {
    a.assign(x.begin() + std::ptrdiff_t(s * in), x.begin() + std::ptrdiff_t((s + 1) * in));
    for (const RefLayer& l : net.layers) {
      if (storage == upe::WeightStorage::bf16_dot)  // the layer's input rounded as the kernel rounds it
        for (double& v : a) v = double(upe::bf16_to_f32(upe::f32_to_bf16(float(v))));
      b.assign(std::size_t(l.out), 0.0);
      for (int o = 0; o < l.out; ++o) {
        double acc = l.bias[std::size_t(o)];
        for (int k = 0; k < l.in; ++k) {
          const std::size_t e = std::size_t(o) * std::size_t(l.in) + std::size_t(k);
          const float w = storage == upe::WeightStorage::f32   ? l.w[e]
                          : storage == upe::WeightStorage::f16 ? upe::f16_to_f32(l.f16[e])
                                                               : upe::bf16_to_f32(l.bf16[e]);
          acc += double(w) * a[std::size_t(k)];
        }
        b[std::size_t(o)] = activate(l.act, acc);
      }
      std::swap(a, b);
    }
    std::copy(a.begin(), a.end(), out.begin() + std::ptrdiff_t(s * no));
  }
  return cache.emplace(key, std::move(out)).first->second;
}

bool peer_supports(benchmark::State& state, const RefNet& net) {
  for (const RefLayer& l : net.layers)
    if (l.act.kind != upe::Activation::relu && l.act.kind != upe::Activation::silu &&
        l.act.kind != upe::Activation::linear) {
      state.SkipWithError("activation not written for the peers");
      return false;
    }
  return true;
}

double max_error(const float* got, const std::vector<double>& ref) {
  double worst = 0.0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const double e = std::fabs(double(got[i]) - ref[i]) / std::max(1.0, std::fabs(ref[i]));
    if (!(e <= worst)) worst = e;  // NaN propagates as "worst"
  }
  return worst;
}

bool check_output(benchmark::State& state, const float* got, const RefNet& net, upe::WeightStorage storage, int batch) {
  const double err = max_error(got, reference(net, storage, batch));
  const double tol = storage == upe::WeightStorage::bf16_dot ? kToleranceBf16Dot : kTolerance;
  if (err <= tol) return true;
  char msg[160];
  std::snprintf(msg, sizeof(msg), "output differs from the double reference by %.3g (tolerance %.0e)", err, tol);
  state.SkipWithError(msg);
  return false;
}

bool check_peer_output(benchmark::State& state, const float* got, const RefNet& net, int batch) {
  if (!check_output(state, got, net, upe::WeightStorage::f32, batch)) return false;
  const std::vector<float>& u = upe_f32_output(net, batch);
  const std::vector<double> ud(u.begin(), u.end());
  const double err = max_error(got, ud);
  if (err <= kTolerance) return true;
  char msg[160];
  std::snprintf(msg, sizeof(msg), "output differs from upe's f32 output by %.3g (tolerance %.0e)", err, kTolerance);
  state.SkipWithError(msg);
  return false;
}

// ---- machine limits --------------------------------------------------------

namespace {

template <class F>
double best_seconds(int runs, F&& f) {
  double best = 1e30;
  for (int r = 0; r < runs; ++r) {
    const double t0 = thread_cpu_seconds();
    f();
    best = std::min(best, thread_cpu_seconds() - t0);
  }
  return best;
}

#if defined(__AVX512F__)
constexpr const char* kIsa = "avx512";
using vreg = __m512;
constexpr int kLanes = 16;
constexpr int kAcc = 24;  // 24 accumulators + 2 constants of 32 zmm
inline vreg vset1(float v) { return _mm512_set1_ps(v); }
inline vreg vfma(vreg a, vreg b, vreg c) { return _mm512_fmadd_ps(a, b, c); }
inline vreg vadd(vreg a, vreg b) { return _mm512_add_ps(a, b); }
inline vreg vload(const float* p) { return _mm512_load_ps(p); }
inline float vsum(vreg a) {  // not _mm512_reduce_add_ps: GCC 12 PR 105593 under -Werror
  alignas(64) float t[16];
  _mm512_store_ps(t, a);
  float s = 0.0f;
  for (float v : t) s += v;
  return s;
}
#elif defined(__AVX2__) && defined(__FMA__)
constexpr const char* kIsa = "avx2+fma";
using vreg = __m256;
constexpr int kLanes = 8;
constexpr int kAcc = 14;  // 14 accumulators + 2 constants of 16 ymm (more would spill)
inline vreg vset1(float v) { return _mm256_set1_ps(v); }
inline vreg vfma(vreg a, vreg b, vreg c) { return _mm256_fmadd_ps(a, b, c); }
inline vreg vadd(vreg a, vreg b) { return _mm256_add_ps(a, b); }
inline vreg vload(const float* p) { return _mm256_load_ps(p); }
inline float vsum(vreg a) {
  alignas(32) float t[8];
  _mm256_store_ps(t, a);
  return t[0] + t[1] + t[2] + t[3] + t[4] + t[5] + t[6] + t[7];
}
#elif defined(__aarch64__) && defined(__ARM_NEON)
constexpr const char* kIsa = "neon";
using vreg = float32x4_t;
constexpr int kLanes = 4;
constexpr int kAcc = 28;
inline vreg vset1(float v) { return vdupq_n_f32(v); }
inline vreg vfma(vreg a, vreg b, vreg c) { return vfmaq_f32(c, a, b); }
inline vreg vadd(vreg a, vreg b) { return vaddq_f32(a, b); }
inline vreg vload(const float* p) { return vld1q_f32(p); }
inline float vsum(vreg a) { return vaddvq_f32(a); }
#else
constexpr const char* kIsa = "scalar";
using vreg = float;
constexpr int kLanes = 1;
constexpr int kAcc = 16;
inline vreg vset1(float v) { return v; }
inline vreg vfma(vreg a, vreg b, vreg c) { return std::fma(a, b, c); }
inline vreg vadd(vreg a, vreg b) { return a + b; }
inline vreg vload(const float* p) { return *p; }
inline float vsum(vreg a) { return a; }
#endif

volatile float g_sink;

// kAcc independent chains acc = acc * m + c (converges to 1, no denormals):
// enough in flight to cover FMA latency x FMA pipes on any current core.
void fma_loop(long iters) {
  vreg acc[kAcc];
  for (int j = 0; j < kAcc; ++j) acc[j] = vset1(1.0f + 0.001f * float(j));
  const vreg m = vset1(g_sink * 0.0f + 0.999999f), c = vset1(1e-6f);
  // Fully unrolled so every accumulator stays in a register (checked in the
  // disassembly: kAcc register-to-register FMAs per iteration, no memory operands).
  for (long i = 0; i < iters; ++i) {
#pragma GCC unroll 32
    for (int j = 0; j < kAcc; ++j) acc[j] = vfma(acc[j], m, c);
  }
  vreg s = acc[0];
  for (int j = 1; j < kAcc; ++j) s = vadd(s, acc[j]);
  g_sink = vsum(s);
}

#if defined(__AVX512BF16__)
// The same shape for vdpbf16ps: 24 chains, each instruction 32 bf16 pairs.
void dot_loop(long iters) {
  __m512 acc[kAcc];
  for (int j = 0; j < kAcc; ++j) acc[j] = vset1(0.001f * float(j));
  __m512bh a = reinterpret_cast<__m512bh>(_mm512_set1_epi32(0x3f803f80));        // (1, 1)
  const __m512bh b = reinterpret_cast<__m512bh>(_mm512_set1_epi32(0x33803380));  // tiny: no overflow
  for (long i = 0; i < iters; ++i) {
#pragma GCC unroll 32
    for (int j = 0; j < kAcc; ++j) acc[j] = _mm512_dpbf16_ps(acc[j], a, b);
  }
  __m512 s = acc[0];
  for (int j = 1; j < kAcc; ++j) s = vadd(s, acc[j]);
  g_sink = vsum(s);
}
constexpr double kDotFlopsPerInstruction = 64.0;
#endif

float read_pass(const float* p, std::size_t n) {
  constexpr int U = 8;  // independent add chains
  vreg a[U];
  for (int j = 0; j < U; ++j) a[j] = vset1(0.0f);
  for (std::size_t i = 0; i + U * kLanes <= n; i += U * kLanes) {
#pragma GCC unroll 8
    for (int j = 0; j < U; ++j) a[j] = vadd(a[j], vload(p + i + std::size_t(j) * kLanes));
  }
  for (int j = 1; j < U; ++j) a[0] = vadd(a[0], a[j]);
  return vsum(a[0]);
}

}  // namespace

double measure_fma_gflops(double seconds) {
  constexpr long kIters = 1 << 20;
  const double flops = double(kIters) * kAcc * kLanes * 2.0;
  const int runs = std::max(3, int(seconds / (flops / 200e9)));
  return flops / best_seconds(runs, [] { fma_loop(kIters); }) * 1e-9;
}

double measure_dot_gflops(double seconds) {
#if defined(__AVX512BF16__)
  constexpr long kIters = 1 << 20;
  const double flops = double(kIters) * kAcc * kDotFlopsPerInstruction;
  const int runs = std::max(3, int(seconds / (flops / 400e9)));
  return flops / best_seconds(runs, [] { dot_loop(kIters); }) * 1e-9;
#else
  static_cast<void>(seconds);
  return 0.0;
#endif
}

double measure_read_gbps(std::size_t bytes, double seconds) {
  upe::AlignedBuffer<float> buf;
  const std::size_t n = bytes / sizeof(float);
  if (!buf.allocate(n)) return 0.0;
  for (std::size_t i = 0; i < n; ++i) buf.data()[i] = float(i & 7);
  // Small buffers: time several passes together so the clock's cost vanishes.
  const int passes = int(std::max<std::size_t>(1, (std::size_t(8) << 20) / bytes));
  read_pass(buf.data(), n);  // warm-up: page faults, bring into the level
  const double per_run = double(bytes) * passes / 50e9;
  const int runs = std::max(5, int(seconds / per_run));
  float sink = 0.0f;
  const double t = best_seconds(runs, [&] {
    for (int p = 0; p < passes; ++p) {
      sink += read_pass(buf.data(), n);
      benchmark::ClobberMemory();  // each pass must reload the buffer
    }
  });
  g_sink = sink;
  return double(bytes) * passes / t * 1e-9;
}

// The cold cases' memory roofline: one pass over a buffer that evict_caches()
// has just pushed out, so it pays what the weights pay there (DRAM latency,
// prefetcher ramp-up, TLB misses, the write-back of the evicting buffer's dirty lines).
double measure_cold_read_gbps(std::size_t bytes, int trials) {
  upe::AlignedBuffer<float> buf;
  const std::size_t n = bytes / sizeof(float);
  if (!buf.allocate(n)) return 0.0;
  for (std::size_t i = 0; i < n; ++i) buf.data()[i] = float(i & 7);
  std::vector<double> t;
  float sink = 0.0f;
  for (int r = 0; r < trials; ++r) {
    evict_caches();
    const double t0 = thread_cpu_seconds();
    sink += read_pass(buf.data(), n);
    benchmark::ClobberMemory();
    t.push_back(thread_cpu_seconds() - t0);
  }
  g_sink = sink;
  std::sort(t.begin(), t.end());
  return double(bytes) / t[t.size() / 2] * 1e-9;
}

const MachineLimits& limits() {
  static const MachineLimits m = [] {
    MachineLimits l;
    l.isa = kIsa;
    const long l2 = sysconf(_SC_LEVEL2_CACHE_SIZE);
    l.l2_size = l2 > 0 ? std::size_t(l2) : (std::size_t(1) << 20);
    l.fma_gflops = measure_fma_gflops(0.2);
    l.dot_gflops = measure_dot_gflops(0.2);
    l.l2_gbps = measure_read_gbps(kL2Bytes, 0.1);
    l.l3_gbps = measure_read_gbps(kL3Bytes, 0.1);
    l.dram_gbps = measure_read_gbps(kDramBytes, 0.3);
    l.cold_gbps = measure_cold_read_gbps(kColdBytes, 41);
    l.cold4_gbps = measure_cold_read_gbps(2 * kColdBytes, 41);
    return l;
  }();
  return m;
}

void register_machine_benchmarks() {
  benchmark::RegisterBenchmark("machine/fma_peak", [](benchmark::State& state) {
    constexpr long kIters = 1 << 16;
    for (auto _ : state) fma_loop(kIters);
    state.counters["GFLOPs"] = benchmark::Counter(double(state.iterations()) * double(kIters) * kAcc * kLanes * 2e-9,
                                                  benchmark::Counter::kIsRate);
    state.SetLabel(std::string(kIsa) + ", " + std::to_string(kAcc) + " accumulators");
  });
#if defined(__AVX512BF16__)
  benchmark::RegisterBenchmark("machine/bf16_dot_peak", [](benchmark::State& state) {
    constexpr long kIters = 1 << 16;
    for (auto _ : state) dot_loop(kIters);
    state.counters["GFLOPs"] =
        benchmark::Counter(double(state.iterations()) * double(kIters) * kAcc * kDotFlopsPerInstruction * 1e-9,
                           benchmark::Counter::kIsRate);
    state.SetLabel("avx512-bf16 vdpbf16ps, " + std::to_string(kAcc) + " accumulators");
  });
#endif
  benchmark::RegisterBenchmark("machine/read_bw/cold_2MiB",
                               [](benchmark::State& state) {
                                 upe::AlignedBuffer<float> buf;
                                 const std::size_t n = kColdBytes / sizeof(float);
                                 if (!buf.allocate(n)) {
                                   state.SkipWithError("out of memory");
                                   return;
                                 }
                                 for (std::size_t i = 0; i < n; ++i) buf.data()[i] = float(i & 7);
                                 float sink = 0.0f;
                                 for (auto _ : state) {
                                   evict_caches();
                                   const double t0 = thread_cpu_seconds();
                                   sink += read_pass(buf.data(), n);
                                   benchmark::ClobberMemory();
                                   state.SetIterationTime(thread_cpu_seconds() - t0);
                                 }
                                 g_sink = sink;
                                 state.counters["GBps"] =
                                     benchmark::Counter(double(state.iterations()) * double(kColdBytes) * 1e-9,
                                                        benchmark::Counter::kIsRate);
                                 state.SetLabel(std::string(kIsa) + ", one pass right after evict_caches()");
                               })
      ->UseManualTime()
      ->Iterations(300);
  const std::pair<const char*, std::size_t> sizes[] = {{"machine/read_bw/L2_512KiB", kL2Bytes},
                                                       {"machine/read_bw/L3_4MiB", kL3Bytes},
                                                       {"machine/read_bw/DRAM_64MiB", kDramBytes}};
  for (const auto& [name, bytes] : sizes) {
    benchmark::RegisterBenchmark(name, [bytes = bytes](benchmark::State& state) {
      upe::AlignedBuffer<float> buf;
      const std::size_t n = bytes / sizeof(float);
      if (!buf.allocate(n)) {
        state.SkipWithError("out of memory");
        return;
      }
      for (std::size_t i = 0; i < n; ++i) buf.data()[i] = float(i & 7);
      float sink = 0.0f;
      for (auto _ : state) {
        sink += read_pass(buf.data(), n);
        benchmark::ClobberMemory();
      }
      g_sink = sink;
      state.counters["GBps"] =
          benchmark::Counter(double(state.iterations()) * double(bytes) * 1e-9, benchmark::Counter::kIsRate);
      state.SetLabel(kIsa);
    });
  }
}

// ---- cold caches -------------------------------------------------------------

void evict_caches() {
  static const std::size_t words = [] {
    std::size_t mb = 64;
    if (const char* e = std::getenv("UPE_BENCH_EVICT_MB")) mb = std::max<std::size_t>(1, std::strtoul(e, nullptr, 10));
    return (mb << 20) / sizeof(std::uint64_t);
  }();
  static const std::unique_ptr<std::uint64_t[]> buf(new std::uint64_t[words]());
  // Read-modify-write with ordinary stores: every line is allocated in the
  // caches (a memset of this size may use non-temporal stores that bypass them).
  std::uint64_t* p = buf.get();
  for (std::size_t i = 0; i < words; ++i) p[i] += i;
  benchmark::DoNotOptimize(p);
  benchmark::ClobberMemory();
}

void timed_loop(benchmark::State& state, bool cold, const std::function<void()>& f) {
  if (!cold) {
    for (auto _ : state) {
      f();
      benchmark::ClobberMemory();
    }
    return;
  }
  for (auto _ : state) {
    evict_caches();
    const double t0 = thread_cpu_seconds();
    f();
    benchmark::ClobberMemory();
    state.SetIterationTime(thread_cpu_seconds() - t0);
  }
}

void set_mlp_counters(benchmark::State& state, const RefNet& net, int batch, double weight_bytes, bool cold,
                      const std::string& label, double peak_gflops) {
  const MachineLimits& m = limits();
  const double calls = double(state.iterations());
  const double flops = net.flops_per_sample() * batch;
  // Cold: the cold read of the buffer closest in size to the weights.
  const char* level = "cold";
  double bw = weight_bytes <= 1.5 * double(kColdBytes) ? m.cold_gbps : m.cold4_gbps;
  if (!cold && weight_bytes <= 0.75 * double(m.l2_size)) {
    level = "L2";
    bw = m.l2_gbps;
  } else if (!cold && weight_bytes <= double(kL3Limit)) {
    level = "L3";
    bw = m.l3_gbps;
  }
  const double t_mem = weight_bytes / (bw * 1e9);
  const double peak = peak_gflops > 0.0 ? peak_gflops : m.fma_gflops;
  const double t_fma = flops / (peak * 1e9);
  const double bound = std::max(t_mem, t_fma);  // seconds per call
  using C = benchmark::Counter;
  state.counters["us_per_sample"] = C(calls * batch * 1e-6, C::kIsRate | C::kInvert);
  state.counters["GFLOPs"] = C(calls * flops * 1e-9, C::kIsRate);
  state.counters["GBps"] = C(calls * weight_bytes * 1e-9, C::kIsRate);
  state.counters["bound_us"] = C(bound / batch * 1e6);
  state.counters["roofline"] = C(calls * bound, C::kIsRate);
  state.counters["x_bound"] = C(calls * bound, C::kIsRate | C::kInvert);
  char b[96];
  std::snprintf(b, sizeof(b), " | bound: %s (%.2f MB / %.0f GB/s, %.2f MFLOP / %.0f GFLOP/s)",
                t_mem >= t_fma ? level : (peak_gflops > 0.0 ? "DOT" : "FMA"), weight_bytes * 1e-6, bw, flops * 1e-6,
                peak);
  state.SetLabel(label + b);
}

}  // namespace bench
