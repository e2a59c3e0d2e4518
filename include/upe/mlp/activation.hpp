// Activations the training side uses, applied in place after a dense layer.
#pragma once

#include <cmath>
#include <cstddef>
#include <string_view>

namespace upe {

enum class Activation : unsigned char { linear, relu, leaky_relu, tanh, sigmoid, silu, elu };

struct ActivationSpec {
  Activation kind = Activation::linear;
  float param = 0.0f;  // leaky_relu slope, elu alpha
};

// Parses "relu", "leaky_relu:0.2", "elu:1.0", ... (the weights format's `N.activations` entries).
[[nodiscard]] inline bool parse_activation(std::string_view text, ActivationSpec& out) {
  std::string_view name = text;
  float param = 0.0f;
  bool has_param = false;
  const std::size_t colon = text.find(':');
  if (colon != std::string_view::npos) {
    name = text.substr(0, colon);
    const std::string_view value = text.substr(colon + 1);
    char buf[32];
    if (value.empty() || value.size() >= sizeof(buf)) return false;
    value.copy(buf, value.size());
    buf[value.size()] = '\0';
    char* end = nullptr;
    param = std::strtof(buf, &end);
    if (end != buf + value.size() || !std::isfinite(param)) return false;
    has_param = true;
  }
  ActivationSpec spec;
  if (name == "linear")
    spec.kind = Activation::linear;
  else if (name == "relu")
    spec.kind = Activation::relu;
  else if (name == "leaky_relu")
    spec = {Activation::leaky_relu, has_param ? param : 0.01f};
  else if (name == "tanh")
    spec.kind = Activation::tanh;
  else if (name == "sigmoid")
    spec.kind = Activation::sigmoid;
  else if (name == "silu")
    spec.kind = Activation::silu;
  else if (name == "elu")
    spec = {Activation::elu, has_param ? param : 1.0f};
  else
    return false;
  if (has_param && spec.kind != Activation::leaky_relu && spec.kind != Activation::elu) return false;
  out = spec;
  return true;
}

// y[b*stride + i] for i < width, b < batch. Written as plain loops so the
// compiler vectorises relu/leaky_relu; the transcendental ones are per element.
inline void apply_activation(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  for (int b = 0; b < batch; ++b) {
    float* row = y + static_cast<std::ptrdiff_t>(b) * stride;
    switch (a.kind) {
      case Activation::linear:
        break;
      case Activation::relu:
        for (int i = 0; i < width; ++i) row[i] = row[i] > 0.0f ? row[i] : 0.0f;
        break;
      case Activation::leaky_relu:
        for (int i = 0; i < width; ++i) row[i] = row[i] > 0.0f ? row[i] : row[i] * a.param;
        break;
      case Activation::tanh:
        for (int i = 0; i < width; ++i) row[i] = std::tanh(row[i]);
        break;
      case Activation::sigmoid:
        for (int i = 0; i < width; ++i) row[i] = 1.0f / (1.0f + std::exp(-row[i]));
        break;
      case Activation::silu:
        for (int i = 0; i < width; ++i) row[i] = row[i] / (1.0f + std::exp(-row[i]));
        break;
      case Activation::elu:
        for (int i = 0; i < width; ++i) row[i] = row[i] > 0.0f ? row[i] : a.param * std::expm1(row[i]);
        break;
    }
  }
}

}  // namespace upe
