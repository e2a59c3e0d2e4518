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
#include <cstdint>
#include <cstring>

namespace upe::kernels {

[[nodiscard]] constexpr int padded_outputs(int out, int panel) { return (out + panel - 1) / panel * panel; }

// `T` is float or std::uint16_t (16-bit bit patterns are moved, never converted).
// The source may sit at any address (a weights file in a caller's buffer): it
// is read byte-wise through memcpy, never through a T pointer.
template <class T>
inline void pack_panels(const void* w_rowmajor, int out, int in, int panel, T* dst) {
  const unsigned char* src = static_cast<const unsigned char*>(w_rowmajor);
  const int padded = padded_outputs(out, panel);
  for (int p = 0; p < padded / panel; ++p)
    for (int k = 0; k < in; ++k)
      for (int i = 0; i < panel; ++i) {
        const int o = p * panel + i;
        T v;
        if (o < out)
          std::memcpy(&v, src + (static_cast<std::ptrdiff_t>(o) * in + k) * static_cast<std::ptrdiff_t>(sizeof(T)),
                      sizeof(T));
        else
          v = T(0);
        dst[(static_cast<std::ptrdiff_t>(p) * in + k) * panel + i] = v;
      }
}

// The layout of the bf16 dot-product kernel: like pack_panels, but inputs in
// pairs (2k, 2k+1) stored next to each other for every output, so one 32-bit
// lane holds the two weights vdpbf16ps multiplies by a broadcast input pair:
// packed[((p * pairs + k2) * P + i) * 2 + t] = W[p * P + i][2 * k2 + t], with
// pairs = ceil(in / 2) and the odd input's partner zero.
inline void pack_panels_pairs(const void* w_rowmajor, int out, int in, int panel, std::uint16_t* dst) {
  const unsigned char* src = static_cast<const unsigned char*>(w_rowmajor);
  const int padded = padded_outputs(out, panel);
  const int pairs = (in + 1) / 2;
  for (int p = 0; p < padded / panel; ++p)
    for (int k2 = 0; k2 < pairs; ++k2)
      for (int i = 0; i < panel; ++i)
        for (int t = 0; t < 2; ++t) {
          const int o = p * panel + i, k = 2 * k2 + t;
          std::uint16_t v = 0;
          if (o < out && k < in) std::memcpy(&v, src + (static_cast<std::ptrdiff_t>(o) * in + k) * 2, sizeof(v));
          dst[((static_cast<std::ptrdiff_t>(p) * pairs + k2) * panel + i) * 2 + t] = v;
        }
}

}  // namespace upe::kernels
