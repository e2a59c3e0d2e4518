// Builds an Mlp from network `net` of a validated weights file
// (the MLP convention of weights_format/SPEC.md: N.<i>.weight, N.<i>.bias,
// N.activations). Load time only: it allocates the packed weights.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string_view>
#include <vector>

#include "upe/mlp/fixed_mlp.hpp"
#include "upe/mlp/mlp.hpp"
#include "upe/weights/half.hpp"
#include "upe/weights/mlp_layout.hpp"
#include "upe/weights/weights_file.hpp"

namespace upe {

[[nodiscard]] inline Status storage_of(DType dtype, WeightStorage& out) {
  switch (dtype) {
    case DType::f32:
      out = WeightStorage::f32;
      return Status::ok();
    case DType::f16:
      out = WeightStorage::f16;
      return Status::ok();
    case DType::bf16:
      out = WeightStorage::bf16;
      return Status::ok();
  }
  return Status::error(ErrorCode::bad_tensor, "dtype %u cannot hold MLP weights", static_cast<unsigned>(dtype));
}

// How a loader keeps the weights in memory. By default as the file stores
// them; `convert` re-encodes them at load time: 16-bit -> f32 is exact,
// f32 -> f16 / bf16 rounds to nearest even (what weights_format/upe_weights.py
// writes, so an f32 file loaded as bf16 runs the same numbers as the bf16
// export of the same network). One file then serves both the accurate and the
// fast configuration.
struct WeightLoadOptions {
  bool convert = false;
  WeightStorage storage = WeightStorage::f32;  // used when convert is true
};

namespace detail {
// `n` weights of `from` (bit patterns for 16-bit) re-encoded as `to` into `dst`.
// `src` may sit at any address (the weights file is the caller's buffer, its
// alignment is only checked relative to the buffer's start): every element is
// read and written through memcpy, never through a float / uint16_t pointer.
inline void convert_weights(const void* src, WeightStorage from, WeightStorage to, std::size_t n,
                            std::vector<unsigned char>& dst) {
  const unsigned char* in = static_cast<const unsigned char*>(src);
  const std::size_t in_bytes = static_cast<std::size_t>(storage_bytes(from));
  const std::size_t out_bytes = static_cast<std::size_t>(storage_bytes(to));
  dst.resize(n * out_bytes);
  for (std::size_t e = 0; e < n; ++e) {
    float v = 0.0f;
    std::uint16_t h = 0;
    if (from == WeightStorage::f32) {
      std::memcpy(&v, in + e * in_bytes, sizeof(v));
    } else {
      std::memcpy(&h, in + e * in_bytes, sizeof(h));
      v = from == WeightStorage::f16 ? f16_to_f32(h) : bf16_to_f32(h);  // files never hold bf16_dot
    }
    unsigned char* out = dst.data() + e * out_bytes;
    if (to == WeightStorage::f32) {
      std::memcpy(out, &v, sizeof(v));
    } else {
      h = to == WeightStorage::f16 ? f32_to_f16(v) : f32_to_bf16(v);  // bf16 and bf16_dot store the same bits
      std::memcpy(out, &h, sizeof(h));
    }
  }
}
}  // namespace detail

// Errors: those of check_mlp_chain and Mlp::create; out_of_memory when an
// allocation fails (no exception escapes).
[[nodiscard]] inline Status load_mlp(const WeightsFile& file, std::string_view net, Mlp& out,
                                     const WeightLoadOptions& options = {}) {
  return detail::catch_allocation_failure("load_mlp", [&]() -> Status {
    MlpLayout layout;
    UPE_TRY(check_mlp_chain(file, net, layout));
    std::vector<DenseLayerSource> layers(layout.layers.size());
    std::vector<std::vector<unsigned char>> converted(layout.layers.size());
    for (std::size_t i = 0; i < layers.size(); ++i) {
      const MlpLayerLayout& l = layout.layers[i];
      DenseLayerSource& d = layers[i];
      d.in = static_cast<int>(l.in);
      d.out = static_cast<int>(l.out);
      UPE_TRY(storage_of(l.weight->dtype, d.storage));
      d.weights = l.weight->data;
      d.bias = l.bias->data;
      d.activation = l.activation;
      if (options.convert && options.storage != d.storage) {
        detail::convert_weights(d.weights, d.storage, options.storage, l.in * l.out, converted[i]);
        d.storage = options.storage;
        d.weights = converted[i].data();
      }
    }
    // Mlp::create packs (copies) the weights, so the converted buffers may go.
    return Mlp::create(layers, out);
  });
}

// The fixed-size variant: the file's shapes must be exactly Sizes...
template <int... Sizes>
[[nodiscard]] inline Status load_fixed_mlp(const WeightsFile& file, std::string_view net, FixedMlp<Sizes...>& out,
                                           const WeightLoadOptions& options = {}) {
  Mlp mlp;
  UPE_TRY(load_mlp(file, net, mlp, options));
  return FixedMlp<Sizes...>::from_mlp(std::move(mlp), out);
}

}  // namespace upe
