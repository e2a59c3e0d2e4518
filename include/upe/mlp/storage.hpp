// How dense-layer weights are stored in memory (chosen at export, kept at load
// unless WeightLoadOptions re-encodes them).
#pragma once

#include <cstdint>
#include <string_view>
#include <type_traits>

namespace upe {

enum class WeightStorage : unsigned char {
  f32,   // IEEE binary32
  f16,   // IEEE binary16 (converted with F16C / NEON fp16 on load into registers)
  bf16,  // bfloat16: the top 16 bits of a binary32
  // bf16 weights AND each layer's input rounded to bf16 (nearest even), then
  // pairs of products summed in f32: the AVX512-BF16 dot product (vdpbf16ps),
  // about 1.5x the f32 FMA rate at large batches. Not a file dtype: chosen at
  // load. Backends without the instruction run the same arithmetic (rounded
  // inputs, exact products, f32 sums) on their f32 FMA kernel. It costs
  // accuracy (activations keep 8 significant bits): see benchmarks/README.md.
  bf16_dot,
};

template <WeightStorage S>
using storage_element_t = std::conditional_t<S == WeightStorage::f32, float, std::uint16_t>;

[[nodiscard]] constexpr int storage_bytes(WeightStorage s) { return s == WeightStorage::f32 ? 4 : 2; }

[[nodiscard]] constexpr const char* storage_name(WeightStorage s) {
  return s == WeightStorage::f32    ? "f32"
         : s == WeightStorage::f16  ? "f16"
         : s == WeightStorage::bf16 ? "bf16"
                                    : "bf16-dot";
}

// The inverse of storage_name (for tools' command lines); false for anything else.
[[nodiscard]] inline bool storage_from_name(std::string_view name, WeightStorage& out) {
  for (WeightStorage s : {WeightStorage::f32, WeightStorage::f16, WeightStorage::bf16, WeightStorage::bf16_dot})
    if (name == storage_name(s)) {
      out = s;
      return true;
    }
  return false;
}

}  // namespace upe
