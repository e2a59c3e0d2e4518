// Peer: LibTorch (ATen), single-threaded, under InferenceMode: at::linear +
// relu_ per layer, as a TorchScript-free C++ forward would run it. Its CPU
// kernels dispatch at run time (OpenBLAS sgemm / oneDNN), independent of
// this binary's ISA flags.
//
// Threads: at::set_num_threads(1) for ATen's OpenMP pool; Debian's OpenBLAS
// (pthread variant) keeps its own pool, so run with OPENBLAS_NUM_THREADS=1
// (the code also calls openblas_set_num_threads(1) when the symbol is there).
#include <cstdlib>
#include <string>

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <c10/core/InferenceMode.h>
#include <torch/version.h>

#include "common.hpp"

extern "C" {
void openblas_set_num_threads(int) __attribute__((weak));
int openblas_get_num_threads() __attribute__((weak));
}

namespace bench {
namespace {

struct TorchMlp {
  std::vector<at::Tensor> w, b;
  std::vector<upe::Activation> act;
  explicit TorchMlp(const RefNet& net) {
    for (const RefLayer& l : net.layers) {
      w.push_back(at::from_blob(const_cast<float*>(l.w.data()), {l.out, l.in}, at::kFloat).clone());
      b.push_back(at::from_blob(const_cast<float*>(l.bias.data()), {l.out}, at::kFloat).clone());
      act.push_back(l.act.kind);
    }
  }
  at::Tensor run(const at::Tensor& x) const {
    at::Tensor h = x;
    for (std::size_t i = 0; i < w.size(); ++i) {
      h = at::linear(h, w[i], b[i]);
      if (act[i] == upe::Activation::relu)
        h.relu_();
      else if (act[i] == upe::Activation::silu)
        at::silu_(h);
    }
    return h;
  }
};

int single_thread() {
  at::set_num_threads(1);
  if (openblas_set_num_threads != nullptr) openblas_set_num_threads(1);
  return openblas_get_num_threads != nullptr ? openblas_get_num_threads() : -1;
}

void run_torch(benchmark::State& state, const RefNet& ref, int batch, bool cold) {
  if (!peer_supports(state, ref)) return;
  static const int blas_threads = single_thread();
  c10::InferenceMode guard;
  const TorchMlp net(ref);
  const std::vector<float>& xv = input(ref, batch);
  const int in = ref.input_size();
  // Batch 1 as a 1-D tensor: at::linear then takes its matrix-vector path
  // (gemv), several times faster here than the [1, in] addmm / sgemm path,
  // which packs the whole weight matrix on every call.
  const at::Tensor x = batch == 1 ? at::from_blob(const_cast<float*>(xv.data()), {in}, at::kFloat)
                                  : at::from_blob(const_cast<float*>(xv.data()), {batch, in}, at::kFloat);
  {
    const at::Tensor y = net.run(x).contiguous();
    if (!check_peer_output(state, y.data_ptr<float>(), ref, batch)) return;
  }
  timed_loop(state, cold, [&] {
    at::Tensor y = net.run(x);
    benchmark::DoNotOptimize(y.data_ptr<float>());
  });
  double bytes = 0;
  for (const at::Tensor& t : net.w) bytes += double(t.numel()) * sizeof(float);
  const char* env = std::getenv("OPENBLAS_NUM_THREADS");
  set_mlp_counters(state, ref, batch, bytes, cold,
                   std::string("libtorch ") + TORCH_VERSION + " f32, aten threads " +
                       std::to_string(at::get_num_threads()) + ", openblas threads " + std::to_string(blas_threads) +
                       (env ? std::string(" (OPENBLAS_NUM_THREADS=") + env + ")" : std::string(" (env unset)")));
}

}  // namespace

void add_torch_impls(std::vector<MlpImpl>& impls) { impls.push_back({"torch-f32", run_torch}); }

}  // namespace bench
