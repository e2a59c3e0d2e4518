// Scalar IEEE binary16 (f16) and bfloat16 (bf16) <-> binary32 conversions.
// float -> 16 bit rounds to nearest, ties to even; NaN stays NaN and Inf stays
// Inf. The f16 conversion matches numpy's float32 -> float16 cast bit for bit
// (the training side writes weights with it), bf16 matches
// weights_format/upe_weights.py. 16 bit -> float is exact.
#pragma once

#include <cstdint>
#include <cstring>

namespace upe {

[[nodiscard]] inline uint32_t float_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  return u;
}

[[nodiscard]] inline float bits_to_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

[[nodiscard]] inline float f16_to_f32(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exp = (h >> 10) & 0x1Fu;
  uint32_t mant = h & 0x3FFu;
  if (exp == 0x1F) return bits_to_float(sign | 0x7F800000u | mant << 13);  // Inf, NaN keeps its payload
  if (exp != 0) return bits_to_float(sign | (exp + 112u) << 23 | mant << 13);
  if (mant == 0) return bits_to_float(sign);
  // Subnormal half (mant * 2^-24): normalise into a float exponent.
  uint32_t e = 113;
  while ((mant & 0x400u) == 0) {
    mant <<= 1;
    --e;
  }
  return bits_to_float(sign | e << 23 | (mant & 0x3FFu) << 13);
}

[[nodiscard]] inline uint16_t f32_to_f16(float f) {
  const uint32_t x = float_bits(f);
  const auto sign = static_cast<uint16_t>((x >> 16) & 0x8000u);
  const uint32_t ax = x & 0x7FFFFFFFu;
  if (ax > 0x7F800000u) {
    // NaN: keep the top payload bits like numpy; never let them all drop to zero (that would be Inf).
    const uint32_t payload = (ax >> 13) & 0x3FFu;
    return static_cast<uint16_t>(sign | 0x7C00u | (payload != 0 ? payload : 1u));
  }
  if (ax >= 0x477FF000u) return static_cast<uint16_t>(sign | 0x7C00u);  // >= 65520 rounds to Inf
  if (ax >= 0x38800000u) {
    // Normal half: rebias the exponent (127 -> 15), then round the 13 dropped bits to even.
    uint32_t v = ax - 0x38000000u;
    v += 0x0FFFu + ((v >> 13) & 1u);
    return static_cast<uint16_t>(sign | v >> 13);
  }
  if (ax < 0x33000000u) return sign;  // below half the smallest subnormal (2^-25): zero
  // Subnormal half: the value in units of 2^-24 is mant * 2^(e - 126).
  const uint32_t e = ax >> 23;
  const uint32_t mant = (ax & 0x7FFFFFu) | 0x800000u;
  const uint32_t shift = 126u - e;  // 14..24
  uint32_t q = mant >> shift;
  const uint32_t rem = mant & ((1u << shift) - 1u);
  const uint32_t half = 1u << (shift - 1u);
  if (rem > half || (rem == half && (q & 1u) != 0)) ++q;  // may carry into the smallest normal: correct
  return static_cast<uint16_t>(sign | q);
}

[[nodiscard]] inline float bf16_to_f32(uint16_t b) { return bits_to_float(static_cast<uint32_t>(b) << 16); }

[[nodiscard]] inline uint16_t f32_to_bf16(float f) {
  const uint32_t x = float_bits(f);
  if ((x & 0x7FFFFFFFu) > 0x7F800000u) return static_cast<uint16_t>((x >> 16) | 0x0040u);  // quiet NaN
  // Round to nearest even; a carry into the exponent (up to Inf) is the right answer.
  return static_cast<uint16_t>((x + 0x7FFFu + ((x >> 16) & 1u)) >> 16);
}

// Non-finite tests on the stored bits (no conversion, no floating-point traps).
[[nodiscard]] inline bool f32_bits_finite(uint32_t u) { return (u & 0x7F800000u) != 0x7F800000u; }
[[nodiscard]] inline bool f16_bits_finite(uint16_t h) { return (h & 0x7C00u) != 0x7C00u; }
[[nodiscard]] inline bool bf16_bits_finite(uint16_t b) { return (b & 0x7F80u) != 0x7F80u; }

}  // namespace upe
