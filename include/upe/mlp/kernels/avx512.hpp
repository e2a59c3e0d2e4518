// AVX-512F backend. Panels of 64 outputs (4 zmm), up to 6 samples per tile:
// 24 accumulators + 4 weight registers fit the 32 zmm registers.
#pragma once

#include <immintrin.h>

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "upe/mlp/kernels/activation_tiled.hpp"
#include "upe/mlp/kernels/dense_tiled.hpp"
#include "upe/weights/half.hpp"

namespace upe::kernels {
inline namespace avx512 {

inline constexpr const char* kBackendName = "avx512";

struct VecAvx512 {
  using reg = __m512;
  static constexpr int kWidth = 16;
  static constexpr int kRegsPerPanel = 4;
  static constexpr int kMaxSamples = 6;
  static reg zero() { return _mm512_setzero_ps(); }
  static reg set1(float v) { return _mm512_set1_ps(v); }
  static reg load_f32(const float* p) { return _mm512_load_ps(p); }
  static void store_f32(float* p, reg v) { _mm512_storeu_ps(p, v); }
  static reg add(reg a, reg b) { return _mm512_add_ps(a, b); }
  static reg fmadd(reg a, reg b, reg c) { return _mm512_fmadd_ps(a, b, c); }
  // The all-lanes masked forms: GCC 12's unmasked intrinsics pass an
  // "undefined" register that trips -Wmaybe-uninitialized (GCC PR 105593).
  static constexpr __mmask16 kAll = 0xFFFF;
  // For the activations (activation_tiled.hpp).
  static reg loadu_f32(const float* p) { return _mm512_loadu_ps(p); }
  static reg sub(reg a, reg b) { return _mm512_sub_ps(a, b); }
  static reg mul(reg a, reg b) { return _mm512_mul_ps(a, b); }
  static reg div(reg a, reg b) { return _mm512_div_ps(a, b); }
  static reg min(reg a, reg b) { return _mm512_maskz_min_ps(kAll, a, b); }
  static reg max(reg a, reg b) { return _mm512_maskz_max_ps(kAll, a, b); }
  static reg round_nearest(reg a) {
    return _mm512_maskz_roundscale_ps(kAll, a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  }
  // 2^n for integral n in [-126, 127]: n + 127 in the exponent bits.
  static reg pow2_int(reg n) {
    const __m512i e = _mm512_add_epi32(_mm512_maskz_cvtps_epi32(kAll, n), _mm512_set1_epi32(127));
    return _mm512_castsi512_ps(_mm512_maskz_slli_epi32(kAll, e, 23));
  }
  template <WeightStorage St>
  static reg load_w(const storage_element_t<St>* p) {
    if constexpr (St == WeightStorage::f32) {
      return _mm512_load_ps(p);
    } else if constexpr (St == WeightStorage::f16) {
      return _mm512_maskz_cvtph_ps(kAll, _mm256_load_si256(reinterpret_cast<const __m256i*>(p)));
    } else {
      // bf16 -> f32 is a 16-bit left shift of the widened bit pattern.
      const __m512i wide = _mm512_maskz_cvtepu16_epi32(kAll, _mm256_load_si256(reinterpret_cast<const __m256i*>(p)));
      return _mm512_castsi512_ps(_mm512_maskz_slli_epi32(kAll, wide, 16));
    }
  }
};

inline constexpr int kPanel = VecAvx512::kRegsPerPanel * VecAvx512::kWidth;

template <WeightStorage St>
inline void dense(const storage_element_t<St>* packed, const float* bias, int padded_out, int in, const float* x,
                  std::ptrdiff_t x_stride, int batch, float* y, std::ptrdiff_t y_stride) {
  detail::dense_tiled<VecAvx512, St>(packed, bias, padded_out, in, x, x_stride, batch, y, y_stride);
}

inline void activate(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  detail::activate_rows<VecAvx512>(a, y, batch, width, stride);
}

#if defined(__AVX512BF16__)
// WeightStorage::bf16_dot with vdpbf16ps (mlp.hpp uses these when the macro is set).
#define UPE_KERNELS_HAVE_BF16_DOT 1

// x rows (x_stride floats apart) -> bf16 rows of 2 * pairs values (the odd
// input's partner 0), rounded to nearest even as f32_to_bf16 does (the
// instruction treats denormal inputs as zero).
inline void to_bf16_pairs(const float* x, std::ptrdiff_t x_stride, int batch, int in, std::uint16_t* dst) {
  const int pairs = (in + 1) / 2;
  for (int b = 0; b < batch; ++b) {
    const float* row = x + b * x_stride;
    std::uint16_t* out = dst + static_cast<std::ptrdiff_t>(b) * 2 * pairs;
    int k = 0;
    for (; k + 16 <= in; k += 16)
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + k),
                          reinterpret_cast<__m256i>(_mm512_cvtneps_pbh(_mm512_loadu_ps(row + k))));
    for (; k < in; ++k) out[k] = f32_to_bf16(row[k]);
    if (in & 1) out[in] = 0;
  }
}

template <int S>
inline void dot_tile(const std::uint16_t* panel, const float* bias, int pairs, const std::uint16_t* x,
                     std::ptrdiff_t x_stride, float* y, std::ptrdiff_t y_stride) {
  constexpr int R = VecAvx512::kRegsPerPanel;
  __m512 acc[S][R];
  for (int r = 0; r < R; ++r) {
    const __m512 b = _mm512_load_ps(bias + r * 16);
    for (int s = 0; s < S; ++s) acc[s][r] = b;
  }
  for (int k2 = 0; k2 < pairs; ++k2) {
    const std::uint16_t* w = panel + static_cast<std::ptrdiff_t>(k2) * kPanel * 2;
    __m512bh wr[R];
    for (int r = 0; r < R; ++r) wr[r] = reinterpret_cast<__m512bh>(_mm512_load_si512(w + r * 32));
    for (int s = 0; s < S; ++s) {
      std::uint32_t pair;  // inputs 2 k2 and 2 k2 + 1 (memcpy: the buffer holds uint16)
      std::memcpy(&pair, x + s * x_stride + 2 * k2, sizeof(pair));
      const __m512bh xb = reinterpret_cast<__m512bh>(_mm512_set1_epi32(static_cast<int>(pair)));
      for (int r = 0; r < R; ++r) acc[s][r] = _mm512_dpbf16_ps(acc[s][r], wr[r], xb);
    }
  }
  for (int s = 0; s < S; ++s)
    for (int r = 0; r < R; ++r) _mm512_storeu_ps(y + s * y_stride + r * 16, acc[s][r]);
}

// y[b][o] = bias[o] + sum over pairs of W x, x from to_bf16_pairs (rows of
// 2 * pairs values), packed by pack_panels_pairs with panel kPanel.
inline void dense_bf16_dot(const std::uint16_t* packed, const float* bias, int padded_out, int pairs,
                           const std::uint16_t* x, int batch, float* y, std::ptrdiff_t y_stride) {
  constexpr int kMaxS = VecAvx512::kMaxSamples;
  const std::ptrdiff_t xs = 2 * static_cast<std::ptrdiff_t>(pairs);
  for (int p = 0; p < padded_out / kPanel; ++p) {
    const std::uint16_t* panel = packed + static_cast<std::ptrdiff_t>(p) * pairs * kPanel * 2;
    const float* b = bias + p * kPanel;
    int s0 = 0;
    for (; s0 + kMaxS <= batch; s0 += kMaxS)
      dot_tile<kMaxS>(panel, b, pairs, x + s0 * xs, xs, y + s0 * y_stride + p * kPanel, y_stride);
    const std::uint16_t* xr = x + s0 * xs;
    float* yr = y + s0 * y_stride + p * kPanel;
    switch (batch - s0) {
      case 0:
        break;
      case 1:
        dot_tile<1>(panel, b, pairs, xr, xs, yr, y_stride);
        break;
      case 2:
        dot_tile<2>(panel, b, pairs, xr, xs, yr, y_stride);
        break;
      case 3:
        dot_tile<3>(panel, b, pairs, xr, xs, yr, y_stride);
        break;
      case 4:
        dot_tile<4>(panel, b, pairs, xr, xs, yr, y_stride);
        break;
      default:
        dot_tile<5>(panel, b, pairs, xr, xs, yr, y_stride);
        break;
    }
  }
}
#endif

}  // namespace avx512
}  // namespace upe::kernels
