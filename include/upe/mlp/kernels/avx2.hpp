// AVX2 + FMA + F16C backend. Panels of 16 outputs (2 ymm), up to 6 samples
// per tile: 12 accumulators + 2 weight registers + 1 broadcast of 16 ymm.
#pragma once

#include <immintrin.h>

#include <cstdint>

#include "upe/mlp/kernels/activation_tiled.hpp"
#include "upe/mlp/kernels/dense_tiled.hpp"

namespace upe::kernels {
inline namespace avx2 {

inline constexpr const char* kBackendName = "avx2";

struct VecAvx2 {
  using reg = __m256;
  static constexpr int kWidth = 8;
  static constexpr int kRegsPerPanel = 2;
  static constexpr int kMaxSamples = 6;
  static reg zero() { return _mm256_setzero_ps(); }
  static reg set1(float v) { return _mm256_set1_ps(v); }
  static reg load_f32(const float* p) { return _mm256_load_ps(p); }
  static void store_f32(float* p, reg v) { _mm256_storeu_ps(p, v); }
  static reg add(reg a, reg b) { return _mm256_add_ps(a, b); }
  static reg fmadd(reg a, reg b, reg c) { return _mm256_fmadd_ps(a, b, c); }
  // For the activations (activation_tiled.hpp).
  static reg loadu_f32(const float* p) { return _mm256_loadu_ps(p); }
  static reg sub(reg a, reg b) { return _mm256_sub_ps(a, b); }
  static reg mul(reg a, reg b) { return _mm256_mul_ps(a, b); }
  static reg div(reg a, reg b) { return _mm256_div_ps(a, b); }
  static reg min(reg a, reg b) { return _mm256_min_ps(a, b); }
  static reg max(reg a, reg b) { return _mm256_max_ps(a, b); }
  static reg round_nearest(reg a) { return _mm256_round_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  // 2^n for integral n in [-126, 127]: n + 127 in the exponent bits.
  static reg pow2_int(reg n) {
    const __m256i e = _mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127));
    return _mm256_castsi256_ps(_mm256_slli_epi32(e, 23));
  }
  template <WeightStorage St>
  static reg load_w(const storage_element_t<St>* p) {
    if constexpr (St == WeightStorage::f32) {
      return _mm256_load_ps(p);
    } else if constexpr (St == WeightStorage::f16) {
      return _mm256_cvtph_ps(_mm_load_si128(reinterpret_cast<const __m128i*>(p)));
    } else {
      const __m256i wide = _mm256_cvtepu16_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(p)));
      return _mm256_castsi256_ps(_mm256_slli_epi32(wide, 16));
    }
  }
};

inline constexpr int kPanel = VecAvx2::kRegsPerPanel * VecAvx2::kWidth;

template <WeightStorage St>
inline void dense(const storage_element_t<St>* packed, const float* bias, int padded_out, int in, const float* x,
                  std::ptrdiff_t x_stride, int batch, float* y, std::ptrdiff_t y_stride) {
  detail::dense_tiled<VecAvx2, St>(packed, bias, padded_out, in, x, x_stride, batch, y, y_stride);
}

inline void activate(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  detail::activate_rows<VecAvx2>(a, y, batch, width, stride);
}

}  // namespace avx2
}  // namespace upe::kernels
