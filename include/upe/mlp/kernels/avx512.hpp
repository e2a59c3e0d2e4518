// AVX-512F backend. Panels of 64 outputs (4 zmm), up to 6 samples per tile:
// 24 accumulators + 4 weight registers fit the 32 zmm registers.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "upe/mlp/kernels/activation_tiled.hpp"
#include "upe/mlp/kernels/dense_tiled.hpp"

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

}  // namespace avx512
}  // namespace upe::kernels
