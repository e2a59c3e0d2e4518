// How dense-layer weights are stored in memory (chosen at export, kept at load).
#pragma once

#include <cstdint>
#include <type_traits>

namespace upe {

enum class WeightStorage : unsigned char {
  f32,   // IEEE binary32
  f16,   // IEEE binary16 (converted with F16C / NEON fp16 on load into registers)
  bf16,  // bfloat16: the top 16 bits of a binary32
};

template <WeightStorage S>
using storage_element_t = std::conditional_t<S == WeightStorage::f32, float, std::uint16_t>;

[[nodiscard]] constexpr int storage_bytes(WeightStorage s) { return s == WeightStorage::f32 ? 4 : 2; }

[[nodiscard]] constexpr const char* storage_name(WeightStorage s) {
  return s == WeightStorage::f32 ? "f32" : (s == WeightStorage::f16 ? "f16" : "bf16");
}

}  // namespace upe
