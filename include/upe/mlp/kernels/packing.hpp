// Packed weight layout shared by the SIMD backends.
//
// A layer W[out][in] (row-major, as PyTorch's nn.Linear stores it) is cut into
// panels of P consecutive outputs (the last one zero-padded). Panel p is stored
// k-major: packed[(p * in + k) * P + i] = W[p * P + i][k]. A kernel then walks
// one contiguous stream per panel, loads P weights for input k with aligned
// vector loads and multiplies them by a broadcast of x[k]: no horizontal sums,
// and the hardware prefetcher sees a single sequential stream.
#pragma once

#include <cstddef>
#include <cstring>

namespace upe::kernels {

[[nodiscard]] constexpr int padded_outputs(int out, int panel) { return (out + panel - 1) / panel * panel; }

// `T` is float or std::uint16_t (16-bit bit patterns are moved, never converted).
template <class T>
inline void pack_panels(const T* w_rowmajor, int out, int in, int panel, T* dst) {
  const int padded = padded_outputs(out, panel);
  for (int p = 0; p < padded / panel; ++p)
    for (int k = 0; k < in; ++k)
      for (int i = 0; i < panel; ++i) {
        const int o = p * panel + i;
        T v;
        if (o < out)
          std::memcpy(&v, w_rowmajor + static_cast<std::ptrdiff_t>(o) * in + k, sizeof(T));
        else
          v = T(0);
        dst[(static_cast<std::ptrdiff_t>(p) * in + k) * panel + i] = v;
      }
}

}  // namespace upe::kernels
