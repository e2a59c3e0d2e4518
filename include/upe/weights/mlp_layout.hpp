// The MLP convention of the weights format (weights_format/SPEC.md §7):
// network N = tensors N.<i>.weight [out, in] and N.<i>.bias [out] (f32) for
// i = 0..L-1, plus the key/value N.activations listing L activations.
// check_mlp_chain validates a network and describes its layers; the MLP
// evaluator is built on that description.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "upe/mlp/activation.hpp"
#include "upe/status.hpp"
#include "upe/weights/weights_file.hpp"

namespace upe {

struct MlpLayerLayout {
  const TensorView* weight = nullptr;  // [out, in], any dtype
  const TensorView* bias = nullptr;    // [out], f32
  uint32_t in = 0, out = 0;
  ActivationSpec activation;  // kind and parameter (leaky_relu slope, elu alpha)
};

// Points into the WeightsFile it was checked against: valid while that object
// lives and is not reassigned (the tensor views themselves point into the file bytes).
struct MlpLayout {
  std::vector<MlpLayerLayout> layers;
  uint32_t input_size = 0, output_size = 0;
};

namespace detail {

[[nodiscard]] inline std::string mlp_tensor_name(std::string_view net, std::size_t layer, const char* suffix) {
  std::string s(net);
  s += '.';
  s += std::to_string(layer);
  s += '.';
  s += suffix;
  return s;
}

// True if `name` is "<net>.<digits>.weight" or "<net>.<digits>.bias" with index >= `layers`:
// a numbering gap would otherwise silently drop the layers after it.
[[nodiscard]] inline bool is_orphan_layer_tensor(std::string_view name, std::string_view net, std::size_t layers) {
  if (name.size() <= net.size() + 1 || name.substr(0, net.size()) != net || name[net.size()] != '.') return false;
  std::string_view rest = name.substr(net.size() + 1);
  const std::size_t dot = rest.find('.');
  if (dot == 0 || dot == std::string_view::npos) return false;
  const std::string_view suffix = rest.substr(dot + 1);
  if (suffix != "weight" && suffix != "bias") return false;
  std::size_t index = 0;
  for (const char c : rest.substr(0, dot)) {
    if (c < '0' || c > '9') return false;
    index = index * 10 + static_cast<std::size_t>(c - '0');
    if (index > 1000000) return true;  // absurd index: certainly not a layer we found
  }
  return index >= layers;
}

[[nodiscard]] inline Status check_mlp_layer(std::string_view net, std::size_t i, const TensorView& w,
                                            const TensorView& b, MlpLayerLayout& layer) {
  if (w.rank != 2 || b.rank != 1 || b.shape[0] != w.shape[0])
    return Status::error(ErrorCode::shape_mismatch,
                         "layer %.*s.%zu: weight must be [out, in] and bias [out] (weight rank %u, bias rank %u)",
                         static_cast<int>(net.size()), net.data(), i, w.rank, b.rank);
  if (b.dtype != DType::f32)
    return Status::error(ErrorCode::bad_tensor, "layer %.*s.%zu: bias is %s, the format keeps biases f32",
                         static_cast<int>(net.size()), net.data(), i, dtype_name(b.dtype));
  layer.weight = &w;
  layer.bias = &b;
  layer.out = w.shape[0];
  layer.in = w.shape[1];
  return Status::ok();
}

[[nodiscard]] inline Status parse_mlp_activations(std::string_view net, std::string_view list,
                                                  std::vector<MlpLayerLayout>& layers) {
  std::size_t n = 0;
  std::size_t pos = 0;
  while (true) {
    while (pos < list.size() && list[pos] == ' ') ++pos;
    if (pos == list.size()) break;
    std::size_t end = list.find(' ', pos);
    if (end == std::string_view::npos) end = list.size();
    if (n < layers.size()) UPE_TRY(parse_activation(list.substr(pos, end - pos), layers[n].activation));
    ++n;
    pos = end;
  }
  if (n != layers.size())
    return Status::error(ErrorCode::shape_mismatch, "'%.*s.activations' lists %zu activations for %zu layers",
                         static_cast<int>(net.size()), net.data(), n, layers.size());
  return Status::ok();
}

}  // namespace detail

// Checks that network `net` follows the MLP convention and describes it:
// missing_tensor (no layer 0, a missing bias, a numbering gap, no activations
// key), shape_mismatch (ranks, bias size, in_{i+1} != out_i, activation count),
// bad_tensor (non-f32 bias), parse_error (unknown activation).
[[nodiscard]] inline Status check_mlp_chain(const WeightsFile& file, std::string_view net, MlpLayout& out) {
  MlpLayout layout;
  for (std::size_t i = 0;; ++i) {
    const TensorView* w = file.find_tensor(detail::mlp_tensor_name(net, i, "weight"));
    if (w == nullptr) break;
    const TensorView* b = file.find_tensor(detail::mlp_tensor_name(net, i, "bias"));
    if (b == nullptr)
      return Status::error(ErrorCode::missing_tensor, "tensor '%.*s.%zu.bias' is missing", static_cast<int>(net.size()),
                           net.data(), i);
    MlpLayerLayout layer;
    UPE_TRY(detail::check_mlp_layer(net, i, *w, *b, layer));
    if (!layout.layers.empty() && layout.layers.back().out != layer.in)
      return Status::error(ErrorCode::shape_mismatch, "layer %.*s.%zu takes %u inputs, layer %zu gives %u outputs",
                           static_cast<int>(net.size()), net.data(), i, layer.in, i - 1, layout.layers.back().out);
    layout.layers.push_back(layer);
  }
  if (layout.layers.empty())
    return Status::error(ErrorCode::missing_tensor, "network '%.*s' has no tensor '%.*s.0.weight'",
                         static_cast<int>(net.size()), net.data(), static_cast<int>(net.size()), net.data());
  for (const TensorView& t : file.tensors())
    if (detail::is_orphan_layer_tensor(t.name, net, layout.layers.size()))
      return Status::error(ErrorCode::missing_tensor, "tensor '%.*s' exists but layer %zu of '%.*s' is missing",
                           static_cast<int>(t.name.size()), t.name.data(), layout.layers.size(),
                           static_cast<int>(net.size()), net.data());
  const std::string key = std::string(net) + ".activations";
  if (!file.has_value(key)) return Status::error(ErrorCode::missing_tensor, "key/value '%s' is missing", key.c_str());
  UPE_TRY(detail::parse_mlp_activations(net, file.value(key), layout.layers));
  layout.input_size = layout.layers.front().in;
  layout.output_size = layout.layers.back().out;
  out = std::move(layout);
  return Status::ok();
}

[[nodiscard]] inline Status check_mlp_chain(const WeightsFile& file, std::string_view net) {
  MlpLayout layout;
  return check_mlp_chain(file, net, layout);
}

}  // namespace upe
