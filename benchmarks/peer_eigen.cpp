// Peer: Eigen 3.4, MatrixXf weights, noalias() GEMV (batch 1) / GEMM, then
// bias + ReLU as one array expression. Built with this binary's ISA flags.
// GCC 12's AVX-512 intrinsics that Eigen's GEBP kernel inlines pass an
// "undefined" register (GCC PR 105593); the warning fires where they are
// inlined, in this file, so it is off for the whole file, not around the include.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif

#include <memory>
#include <string>

#include <Eigen/Core>

#include "common.hpp"

namespace bench {
namespace {

struct EigenMlp {
  std::vector<Eigen::MatrixXf> w;  // [out x in], column-major
  std::vector<Eigen::VectorXf> b;
  std::vector<bool> relu;
  std::vector<Eigen::MatrixXf> h;   // per layer [out x batch], allocated once
  std::vector<Eigen::VectorXf> hv;  // batch 1

  EigenMlp(int batch) {
    for (const RefLayer& l : model()) {
      using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
      w.emplace_back(Eigen::Map<const RowMajor>(l.w.data(), l.out, l.in));
      b.emplace_back(Eigen::Map<const Eigen::VectorXf>(l.bias.data(), l.out));
      relu.push_back(l.relu);
      h.emplace_back(l.out, batch);
      hv.emplace_back(l.out);
    }
  }

  // x: batch samples of kInput floats, sample-major (= column-major [in x batch]).
  const float* run(const float* x, int batch) {
    if (batch == 1) {
      for (std::size_t i = 0; i < w.size(); ++i) {
        if (i == 0)
          hv[i].noalias() = w[i] * Eigen::Map<const Eigen::VectorXf>(x, kInput);
        else
          hv[i].noalias() = w[i] * hv[i - 1];
        if (relu[i])
          hv[i].array() = (hv[i].array() + b[i].array()).max(0.0f);
        else
          hv[i] += b[i];
      }
      return hv.back().data();
    }
    for (std::size_t i = 0; i < w.size(); ++i) {
      if (i == 0)
        h[i].noalias() = w[i] * Eigen::Map<const Eigen::MatrixXf>(x, kInput, batch);
      else
        h[i].noalias() = w[i] * h[i - 1];
      if (relu[i])
        h[i].array() = (h[i].array().colwise() + b[i].array()).max(0.0f);
      else
        h[i].colwise() += b[i];
    }
    return h.back().data();
  }
};

void run_eigen(benchmark::State& state, int batch, bool cold) {
  EigenMlp net(batch);
  const std::vector<float>& x = input(batch);
  if (!check_peer_output(state, net.run(x.data(), batch), batch)) return;
  timed_loop(state, cold, [&] { benchmark::DoNotOptimize(net.run(x.data(), batch)); });
  double bytes = 0;
  for (const auto& m : net.w) bytes += double(m.size()) * sizeof(float);
  set_mlp_counters(state, batch, bytes, cold,
                   "eigen " + std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                       std::to_string(EIGEN_MINOR_VERSION) + " (" + Eigen::SimdInstructionSetsInUse() + ") f32");
}

}  // namespace

void add_eigen_impls(std::vector<MlpImpl>& impls) {
  impls.push_back({std::string("eigen-") + limits().isa + "-f32", run_eigen});
}

}  // namespace bench
