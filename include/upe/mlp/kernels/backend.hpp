// Compile-time choice of the dense-layer backend from the target ISA.
// Every backend file defines the same names (kBackendName, kPanel, dense<St>, activate)
// in its own inline namespace, so exactly one is visible as upe::kernels::*
// while the mangled names stay distinct between translation units built for
// different ISAs (no ODR clash when an engine mixes them).
#pragma once

#if defined(UPE_FORCE_SCALAR)
#include "upe/mlp/kernels/scalar.hpp"
#elif defined(__AVX512F__)
#include "upe/mlp/kernels/avx512.hpp"
#elif defined(__AVX2__) && defined(__FMA__) && defined(__F16C__)
#include "upe/mlp/kernels/avx2.hpp"
#elif defined(__aarch64__) && defined(__ARM_NEON)
#include "upe/mlp/kernels/neon.hpp"
#else
#include "upe/mlp/kernels/scalar.hpp"
#endif
