// Peer: Eigen 3.4, MatrixXf weights, noalias() GEMV (batch 1) / GEMM, then
// bias + activation as one array expression (ReLU: max; SiLU: x / (1 + e^-x)
// with Eigen's vectorised exp). Built with this binary's ISA flags.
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
  std::vector<upe::Activation> act;
  std::vector<Eigen::MatrixXf> h;   // per layer [out x batch], allocated once
  std::vector<Eigen::VectorXf> hv;  // batch 1
  int input = 0;

  EigenMlp(const RefNet& net, int batch) : input(net.input_size()) {
    for (const RefLayer& l : net.layers) {
      using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
      w.emplace_back(Eigen::Map<const RowMajor>(l.w.data(), l.out, l.in));
      b.emplace_back(Eigen::Map<const Eigen::VectorXf>(l.bias.data(), l.out));
      act.push_back(l.act.kind);
      h.emplace_back(l.out, batch);
      hv.emplace_back(l.out);
    }
  }

  template <class M, class B>
  static void bias_act(M& m, const B& bias, upe::Activation a) {
    if (a == upe::Activation::relu)
      m.array() = (m.array().colwise() + bias.array()).max(0.0f);
    else if (a == upe::Activation::silu)
      m.array() = (m.array().colwise() + bias.array()) / (1.0f + (-(m.array().colwise() + bias.array())).exp());
    else
      m.colwise() += bias;
  }

  // x: batch samples of `input` floats, sample-major (= column-major [in x batch]).
  const float* run(const float* x, int batch) {
    if (batch == 1) {
      for (std::size_t i = 0; i < w.size(); ++i) {
        if (i == 0)
          hv[i].noalias() = w[i] * Eigen::Map<const Eigen::VectorXf>(x, input);
        else
          hv[i].noalias() = w[i] * hv[i - 1];
        bias_act(hv[i], b[i], act[i]);
      }
      return hv.back().data();
    }
    for (std::size_t i = 0; i < w.size(); ++i) {
      if (i == 0)
        h[i].noalias() = w[i] * Eigen::Map<const Eigen::MatrixXf>(x, input, batch);
      else
        h[i].noalias() = w[i] * h[i - 1];
      bias_act(h[i], b[i], act[i]);
    }
    return h.back().data();
  }
};

void run_eigen(benchmark::State& state, const RefNet& ref, int batch, bool cold) {
  if (!peer_supports(state, ref)) return;
  EigenMlp net(ref, batch);
  const std::vector<float>& x = input(ref, batch);
  if (!check_peer_output(state, net.run(x.data(), batch), ref, batch)) return;
  timed_loop(state, cold, [&] { benchmark::DoNotOptimize(net.run(x.data(), batch)); });
  double bytes = 0;
  for (const auto& m : net.w) bytes += double(m.size()) * sizeof(float);
  set_mlp_counters(state, ref, batch, bytes, cold,
                   "eigen " + std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                       std::to_string(EIGEN_MINOR_VERSION) + " (" + Eigen::SimdInstructionSetsInUse() + ") f32");
}

}  // namespace

void add_eigen_impls(std::vector<MlpImpl>& impls) {
  impls.push_back({std::string("eigen-") + limits().isa + "-f32", run_eigen});
}

}  // namespace bench
