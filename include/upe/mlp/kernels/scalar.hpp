// Scalar reference backend: plain row-major dot products in input order.
// It is the reference the SIMD backends are tested against and the fallback
// on any ISA without one (force it with UPE_FORCE_SCALAR).
#pragma once

#include <cstddef>

#include "upe/mlp/activation.hpp"
#include "upe/mlp/storage.hpp"
#include "upe/weights/half.hpp"

namespace upe::kernels {
inline namespace scalar {

inline constexpr const char* kBackendName = "scalar";
inline constexpr int kPanel = 1;  // row-major: packing is the identity

template <WeightStorage St>
[[nodiscard]] inline float weight_to_f32(storage_element_t<St> w) {
  if constexpr (St == WeightStorage::f32)
    return w;
  else if constexpr (St == WeightStorage::f16)
    return f16_to_f32(w);
  else
    return bf16_to_f32(w);
}

template <WeightStorage St>
inline void dense(const storage_element_t<St>* packed, const float* bias, int padded_out, int in, const float* x,
                  std::ptrdiff_t x_stride, int batch, float* y, std::ptrdiff_t y_stride) {
  for (int b = 0; b < batch; ++b)
    for (int o = 0; o < padded_out; ++o) {
      const storage_element_t<St>* row = packed + static_cast<std::ptrdiff_t>(o) * in;
      float acc = bias[o];
      for (int k = 0; k < in; ++k) acc += weight_to_f32<St>(row[k]) * x[b * x_stride + k];
      y[b * y_stride + o] = acc;
    }
}

// The reference activations: libm per element.
inline void activate(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  apply_activation(a, y, batch, width, stride);
}

}  // namespace scalar
}  // namespace upe::kernels
