// The register-tiled dense kernel every SIMD backend instantiates with its own
// vector traits `V` (see avx512.hpp, avx2.hpp, neon.hpp).
//
// One tile = one panel of V::kRegsPerPanel * V::kWidth outputs for S samples:
// S * kRegsPerPanel accumulators live in registers, each input k costs
// kRegsPerPanel weight loads, S broadcasts and S * kRegsPerPanel FMAs.
//  * batch 1 (matrix-vector) is bound by reading the weights; two interleaved
//    accumulator sets hide the FMA latency when the weights come from L1/L2.
//  * batch N (matrix-matrix) walks the same panel for S samples at a time, so
//    each weight load feeds S FMAs and the loop is bound by FMA throughput.
#pragma once

#include <cstddef>

#include "upe/mlp/storage.hpp"

namespace upe::kernels::detail {

template <class V, WeightStorage St, int S>
inline void dense_tile(const storage_element_t<St>* panel, const float* bias, int in, const float* x,
                       std::ptrdiff_t x_stride, float* y, std::ptrdiff_t y_stride) {
  constexpr int R = V::kRegsPerPanel;
  constexpr int P = R * V::kWidth;
  using reg = typename V::reg;
  reg acc[S][R];
  for (int r = 0; r < R; ++r) {
    const reg b = V::load_f32(bias + r * V::kWidth);
    for (int s = 0; s < S; ++s) acc[s][r] = b;
  }
  int k = 0;
  if constexpr (S <= 2) {
    // Second accumulator set: independent FMA chains for the latency-bound case.
    reg acc2[S][R];
    for (int s = 0; s < S; ++s)
      for (int r = 0; r < R; ++r) acc2[s][r] = V::zero();
    for (; k + 1 < in; k += 2) {
      const storage_element_t<St>* w0 = panel + static_cast<std::ptrdiff_t>(k) * P;
      const storage_element_t<St>* w1 = w0 + P;
      for (int r = 0; r < R; ++r) {
        const reg wa = V::template load_w<St>(w0 + r * V::kWidth);
        const reg wb = V::template load_w<St>(w1 + r * V::kWidth);
        for (int s = 0; s < S; ++s) {
          acc[s][r] = V::fmadd(wa, V::set1(x[s * x_stride + k]), acc[s][r]);
          acc2[s][r] = V::fmadd(wb, V::set1(x[s * x_stride + k + 1]), acc2[s][r]);
        }
      }
    }
    for (int s = 0; s < S; ++s)
      for (int r = 0; r < R; ++r) acc[s][r] = V::add(acc[s][r], acc2[s][r]);
  }
  for (; k < in; ++k) {
    const storage_element_t<St>* w = panel + static_cast<std::ptrdiff_t>(k) * P;
    reg wr[R];
    for (int r = 0; r < R; ++r) wr[r] = V::template load_w<St>(w + r * V::kWidth);
    for (int s = 0; s < S; ++s) {
      const reg xb = V::set1(x[s * x_stride + k]);
      for (int r = 0; r < R; ++r) acc[s][r] = V::fmadd(wr[r], xb, acc[s][r]);
    }
  }
  for (int s = 0; s < S; ++s)
    for (int r = 0; r < R; ++r) V::store_f32(y + s * y_stride + r * V::kWidth, acc[s][r]);
}

// y[b][o] = bias[o] + sum_k W[o][k] x[b][k] for all padded outputs o.
// `packed` is in the layout of packing.hpp with panel width R * kWidth,
// `bias` is zero-padded to padded_out, y rows hold at least padded_out floats.
template <class V, WeightStorage St>
inline void dense_tiled(const storage_element_t<St>* packed, const float* bias, int padded_out, int in, const float* x,
                        std::ptrdiff_t x_stride, int batch, float* y, std::ptrdiff_t y_stride) {
  constexpr int P = V::kRegsPerPanel * V::kWidth;
  constexpr int kMaxS = V::kMaxSamples;
  for (int p = 0; p < padded_out / P; ++p) {
    const storage_element_t<St>* panel = packed + static_cast<std::ptrdiff_t>(p) * in * P;
    const float* b = bias + p * P;
    int s0 = 0;
    for (; s0 + kMaxS <= batch; s0 += kMaxS)
      dense_tile<V, St, kMaxS>(panel, b, in, x + s0 * x_stride, x_stride, y + s0 * y_stride + p * P, y_stride);
    const int rest = batch - s0;
    const float* xr = x + s0 * x_stride;
    float* yr = y + s0 * y_stride + p * P;
    // Tails get their own fully unrolled tile so the accumulators stay in registers.
    switch (rest) {
      case 0:
        break;
      case 1:
        dense_tile<V, St, 1>(panel, b, in, xr, x_stride, yr, y_stride);
        break;
      case 2:
        dense_tile<V, St, 2>(panel, b, in, xr, x_stride, yr, y_stride);
        break;
      case 3:
        dense_tile<V, St, (3 < kMaxS ? 3 : 1)>(panel, b, in, xr, x_stride, yr, y_stride);
        break;
      case 4:
        dense_tile<V, St, (4 < kMaxS ? 4 : 1)>(panel, b, in, xr, x_stride, yr, y_stride);
        break;
      case 5:
        dense_tile<V, St, (5 < kMaxS ? 5 : 1)>(panel, b, in, xr, x_stride, yr, y_stride);
        break;
      default:
        for (int s = 0; s < rest; ++s)
          dense_tile<V, St, 1>(panel, b, in, xr + s * x_stride, x_stride, yr + s * y_stride, y_stride);
        break;
    }
  }
}

}  // namespace upe::kernels::detail
