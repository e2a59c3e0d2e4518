// Activations in SIMD registers, instantiated by every SIMD backend with its
// vector traits `V` (avx512.hpp, avx2.hpp, neon.hpp). The trained models use
// SiLU between layers; with std::exp per element it cost more than the dense
// layers themselves at batch 64 (the per-element libm call is ~3 ns).
//
// exp: Cody-Waite range reduction x = n ln2 + r, |r| <= ln2/2, then the
// classic Cephes degree-6 polynomial for e^r (relative error ~1e-7, about
// 2 ulp), scaled by 2^n built from its exponent bits. x is clamped to
// [-87, 88] so that 2^n stays a normal float: silu, sigmoid and elu saturate
// long before that (sigmoid(-87) = 1.6e-38), so the clamp changes nothing the
// layers can see. NaN inputs stay NaN: every formula below multiplies or
// divides x itself (or adds it) after the exp.
#pragma once

#include <cstddef>

#include "upe/mlp/activation.hpp"

namespace upe::kernels::detail {

template <class V>
inline typename V::reg exp_clamped(typename V::reg x) {
  using reg = typename V::reg;
  x = V::min(V::max(x, V::set1(-87.0f)), V::set1(88.0f));
  const reg n = V::round_nearest(V::mul(x, V::set1(1.44269504088896341f)));
  // ln2 split in a part exact in float (few mantissa bits) and the rest.
  reg r = V::fmadd(n, V::set1(-0.693359375f), x);
  r = V::fmadd(n, V::set1(2.12194440e-4f), r);
  reg p = V::set1(1.9875691500e-4f);
  p = V::fmadd(p, r, V::set1(1.3981999507e-3f));
  p = V::fmadd(p, r, V::set1(8.3334519073e-3f));
  p = V::fmadd(p, r, V::set1(4.1665795894e-2f));
  p = V::fmadd(p, r, V::set1(1.6666665459e-1f));
  p = V::fmadd(p, r, V::set1(5.0000001201e-1f));
  const reg e = V::add(V::fmadd(p, V::mul(r, r), r), V::set1(1.0f));
  return V::mul(e, V::pow2_int(n));
}

template <class V>
inline typename V::reg activate_reg(Activation kind, float param, typename V::reg x) {
  using reg = typename V::reg;
  const reg one = V::set1(1.0f);
  switch (kind) {
    case Activation::silu:
      return V::div(x, V::add(one, exp_clamped<V>(V::sub(V::zero(), x))));
    case Activation::sigmoid: {
      // 1 / (1 + e^-x) would drop a NaN x in the clamp; x - x is 0 or NaN.
      const reg s = V::div(one, V::add(one, exp_clamped<V>(V::sub(V::zero(), x))));
      return V::add(s, V::sub(x, x));
    }
    case Activation::elu: {
      // x > 0 ? x : alpha (e^x - 1), branch-free: e^min(x,0) - 1 is 0 for x > 0.
      const reg neg = V::min(x, V::zero());
      const reg tail = V::mul(V::set1(param), V::sub(exp_clamped<V>(neg), one));
      return V::add(V::add(V::max(x, V::zero()), tail), V::sub(x, x));
    }
    default:
      return x;  // not reached: the other kinds go through apply_activation
  }
}

// y[b*stride + i] for i < width, b < batch, in place. Rows need no alignment;
// a row's tail is run through a full register in a local buffer so every
// element gets the same arithmetic.
template <class V>
inline void activate_rows(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  if (a.kind != Activation::silu && a.kind != Activation::sigmoid && a.kind != Activation::elu) {
    apply_activation(a, y, batch, width, stride);  // linear, relu, leaky_relu vectorise as written; tanh: libm
    return;
  }
  constexpr int W = V::kWidth;
  for (int b = 0; b < batch; ++b) {
    float* row = y + static_cast<std::ptrdiff_t>(b) * stride;
    int i = 0;
    for (; i + W <= width; i += W) V::store_f32(row + i, activate_reg<V>(a.kind, a.param, V::loadu_f32(row + i)));
    if (i < width) {
      float tail[W] = {};
      for (int t = 0; t < width - i; ++t) tail[t] = row[i + t];
      V::store_f32(tail, activate_reg<V>(a.kind, a.param, V::loadu_f32(tail)));
      for (int t = 0; t < width - i; ++t) row[i + t] = tail[t];
    }
  }
}

}  // namespace upe::kernels::detail
