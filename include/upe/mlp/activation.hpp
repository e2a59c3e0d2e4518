// Activations the training side uses, applied in place after a dense layer.
#pragma once

#include <charconv>
#include <cmath>
#include <cstddef>
#include <string_view>
#include <system_error>

#include "upe/status.hpp"

namespace upe {

enum class Activation : unsigned char { linear, relu, leaky_relu, tanh, sigmoid, silu, elu };

struct ActivationSpec {
  Activation kind = Activation::linear;
  float param = 0.0f;  // leaky_relu slope, elu alpha
};

// Parses one token of a network's `N.activations` list (weights_format/SPEC.md):
// "relu", "leaky_relu:0.2" (slope, default 0.01), "elu:1.0" (alpha, default 1), ...
[[nodiscard]] inline Status parse_activation(std::string_view token, ActivationSpec& out) {
  struct Entry {
    std::string_view name;
    Activation kind;
    float default_param;
    bool takes_param;
  };
  static constexpr Entry kEntries[] = {
      {"linear", Activation::linear, 0.0f, false},
      {"relu", Activation::relu, 0.0f, false},
      {"leaky_relu", Activation::leaky_relu, 0.01f, true},
      {"tanh", Activation::tanh, 0.0f, false},
      {"sigmoid", Activation::sigmoid, 0.0f, false},
      {"silu", Activation::silu, 0.0f, false},
      {"elu", Activation::elu, 1.0f, true},
  };
  const std::size_t colon = token.find(':');
  const std::string_view name = token.substr(0, colon);
  for (const Entry& e : kEntries) {
    if (e.name != name) continue;
    ActivationSpec spec{e.kind, e.default_param};
    if (colon != std::string_view::npos) {
      const std::string_view text = token.substr(colon + 1);
      // from_chars: locale-independent, unlike strtof.
      const auto r = std::from_chars(text.data(), text.data() + text.size(), spec.param);
      if (!e.takes_param || text.empty() || r.ec != std::errc() || r.ptr != text.data() + text.size() ||
          !std::isfinite(spec.param))
        return Status::error(ErrorCode::parse_error, "activation '%.*s' has a bad parameter",
                             static_cast<int>(token.size()), token.data());
    }
    out = spec;
    return Status::ok();
  }
  return Status::error(ErrorCode::parse_error, "unknown activation '%.*s'", static_cast<int>(token.size()),
                       token.data());
}

// y[b*stride + i] for i < width, b < batch: the scalar reference (libm per
// element); the SIMD backends run silu, sigmoid and elu in registers
// (kernels/activation_tiled.hpp) and call this for the rest. The comparisons
// are written so that a NaN stays NaN (never silently becomes 0).
inline void apply_activation(const ActivationSpec& a, float* y, int batch, int width, int stride) {
  for (int b = 0; b < batch; ++b) {
    float* row = y + static_cast<std::ptrdiff_t>(b) * stride;
    switch (a.kind) {
      case Activation::linear:
        break;
      case Activation::relu:
        for (int i = 0; i < width; ++i) row[i] = row[i] < 0.0f ? 0.0f : row[i];
        break;
      case Activation::leaky_relu:
        for (int i = 0; i < width; ++i) row[i] = row[i] < 0.0f ? row[i] * a.param : row[i];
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
        for (int i = 0; i < width; ++i) row[i] = row[i] <= 0.0f ? a.param * std::expm1(row[i]) : row[i];
        break;
    }
  }
}

}  // namespace upe
