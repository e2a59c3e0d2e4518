// AArch64 NEON backend. Panels of 16 outputs (4 q registers), up to 6 samples
// per tile: 24 accumulators + 4 weight registers of the 32 v registers.
#pragma once

#include <arm_neon.h>

#include <cstdint>

#include "upe/mlp/kernels/activation_tiled.hpp"
#include "upe/mlp/kernels/dense_tiled.hpp"

namespace upe::kernels {
inline namespace neon {

inline constexpr const char* kBackendName = "neon";

struct VecNeon {
  using reg = float32x4_t;
  static constexpr int kWidth = 4;
  static constexpr int kRegsPerPanel = 4;
  static constexpr int kMaxSamples = 6;
  static reg zero() { return vdupq_n_f32(0.0f); }
  static reg set1(float v) { return vdupq_n_f32(v); }
  static reg load_f32(const float* p) { return vld1q_f32(p); }
  static void store_f32(float* p, reg v) { vst1q_f32(p, v); }
  static reg add(reg a, reg b) { return vaddq_f32(a, b); }
  static reg fmadd(reg a, reg b, reg c) { return vfmaq_f32(c, a, b); }
  // For the activations (activation_tiled.hpp).
  static reg loadu_f32(const float* p) { return vld1q_f32(p); }
  static reg sub(reg a, reg b) { return vsubq_f32(a, b); }
  static reg mul(reg a, reg b) { return vmulq_f32(a, b); }
  static reg div(reg a, reg b) { return vdivq_f32(a, b); }
  static reg min(reg a, reg b) { return vminq_f32(a, b); }
  static reg max(reg a, reg b) { return vmaxq_f32(a, b); }
  static reg round_nearest(reg a) { return vrndnq_f32(a); }
  // 2^n for integral n in [-126, 127]: n + 127 in the exponent bits.
  static reg pow2_int(reg n) {
    const int32x4_t e = vaddq_s32(vcvtq_s32_f32(n), vdupq_n_s32(127));
    return vreinterpretq_f32_s32(vshlq_n_s32(e, 23));
  }
  template <WeightStorage St>
  static reg load_w(const storage_element_t<St>* p) {
    if constexpr (St == WeightStorage::f32) {
      return vld1q_f32(p);
    } else if constexpr (St == WeightStorage::f16) {
      return vcvt_f32_f16(vreinterpret_f16_u16(vld1_u16(p)));
    } else {
      return vreinterpretq_f32_u32(vshll_n_u16(vld1_u16(p), 16));
    }
  }
};

inline constexpr int kPanel = VecNeon::kRegsPerPanel * VecNeon::kWidth;

template <WeightStorage St>
inline void dense(const storage_element_t<St>* packed, const float* bias, int padded_out, int in, const float* x,
                  std::ptrdiff_t x_stride, int batch, float* y, std::ptrdiff_t y_stride) {
  detail::dense_tiled<VecNeon, St>(packed, bias, padded_out, in, x, x_stride, batch, y, y_stride);
}

inline void activate(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  detail::activate_rows<VecNeon>(a, y, batch, width, stride);
}

}  // namespace neon
}  // namespace upe::kernels
