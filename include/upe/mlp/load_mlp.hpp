// Builds an Mlp from network `net` of a validated weights file
// (the MLP convention of weights_format/SPEC.md: N.<i>.weight, N.<i>.bias,
// N.activations). Load time only: it allocates the packed weights.
#pragma once

#include <string_view>
#include <vector>

#include "upe/mlp/fixed_mlp.hpp"
#include "upe/mlp/mlp.hpp"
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

[[nodiscard]] inline Status load_mlp(const WeightsFile& file, std::string_view net, Mlp& out) {
  MlpLayout layout;
  UPE_TRY(check_mlp_chain(file, net, layout));
  std::vector<DenseLayerSource> layers(layout.layers.size());
  for (std::size_t i = 0; i < layers.size(); ++i) {
    const MlpLayerLayout& l = layout.layers[i];
    DenseLayerSource& d = layers[i];
    d.in = static_cast<int>(l.in);
    d.out = static_cast<int>(l.out);
    UPE_TRY(storage_of(l.weight->dtype, d.storage));
    d.weights = l.weight->data;
    d.bias = l.bias->data;
    d.activation = l.activation;
  }
  return Mlp::create(layers, out);
}

// The fixed-size variant: the file's shapes must be exactly Sizes...
template <int... Sizes>
[[nodiscard]] inline Status load_fixed_mlp(const WeightsFile& file, std::string_view net, FixedMlp<Sizes...>& out) {
  Mlp mlp;
  UPE_TRY(load_mlp(file, net, mlp));
  return FixedMlp<Sizes...>::from_mlp(std::move(mlp), out);
}

}  // namespace upe
