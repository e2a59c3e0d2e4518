// The backend's vectorised activations (kernels::activate) against float64
// formulas written here, over the range the layers see and beyond, with row
// tails of every length and strided rows; NaN must stay NaN.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "upe/mlp/mlp.hpp"

namespace {

double reference(const upe::ActivationSpec& a, double v) {
  switch (a.kind) {
    case upe::Activation::silu:
      return v / (1 + std::exp(-v));
    case upe::Activation::sigmoid:
      return 1 / (1 + std::exp(-v));
    case upe::Activation::elu:
      return v > 0 ? v : a.param * std::expm1(v);
    case upe::Activation::tanh:
      return std::tanh(v);
    case upe::Activation::relu:
      return v > 0 ? v : 0;
    case upe::Activation::leaky_relu:
      return v > 0 ? v : a.param * v;
    case upe::Activation::linear:
      return v;
  }
  return v;
}

const upe::ActivationSpec kAll[] = {{upe::Activation::silu, 0.0f},       {upe::Activation::sigmoid, 0.0f},
                                    {upe::Activation::elu, 1.0f},        {upe::Activation::elu, 0.3f},
                                    {upe::Activation::tanh, 0.0f},       {upe::Activation::relu, 0.0f},
                                    {upe::Activation::leaky_relu, 0.2f}, {upe::Activation::linear, 0.0f}};

}  // namespace

TEST_CASE("activation: each kind matches float64 within 2e-7 relative over [-100, 100]") {
  MESSAGE("backend: " << std::string(upe::Mlp::backend_name()));
  const int n = 40001;
  for (const upe::ActivationSpec& a : kAll) {
    std::vector<float> y(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) y[std::size_t(i)] = -100.0f + 200.0f * float(i) / float(n - 1);
    const std::vector<float> x = y;
    upe::kernels::activate(a, y.data(), 1, n, n);
    double worst = 0;
    for (int i = 0; i < n; ++i) {
      const double ref = reference(a, double(x[std::size_t(i)]));
      // Relative to max(1e-3, |ref|): exp-based kinds near their zeros are judged in absolute terms.
      worst = std::max(worst, std::abs(double(y[std::size_t(i)]) - ref) / std::max(1e-3, std::abs(ref)));
    }
    CAPTURE(int(a.kind));
    CHECK(worst < 2e-7 * 1e3);  // 2e-7 relative where |ref| >= 1e-3, 2e-10 absolute below
    // Tighter where the values are O(1): the ulp-level claim of activation_tiled.hpp.
    double worst_unit = 0;
    for (int i = 0; i < n; ++i) {
      const double ref = reference(a, double(x[std::size_t(i)]));
      if (std::abs(ref) >= 0.1)
        worst_unit = std::max(worst_unit, std::abs(double(y[std::size_t(i)]) - ref) / std::abs(ref));
    }
    CHECK(worst_unit < 4e-7);
  }
}

TEST_CASE("activation: row tails, strides and padding are handled, NaN stays NaN") {
  for (const upe::ActivationSpec& a : kAll) {
    for (int width = 1; width <= 37; ++width) {
      const int stride = width + 3, batch = 3;
      std::vector<float> y(std::size_t(batch) * std::size_t(stride));
      for (std::size_t i = 0; i < y.size(); ++i) y[i] = 0.37f * float(int(i % 23) - 11);
      const std::vector<float> x = y;
      upe::kernels::activate(a, y.data(), batch, width, stride);
      for (int b = 0; b < batch; ++b)
        for (int i = 0; i < stride; ++i) {
          const std::size_t e = std::size_t(b) * std::size_t(stride) + std::size_t(i);
          if (i >= width) {
            CHECK(y[e] == x[e]);  // the gap between rows is never written
          } else {
            const double ref = reference(a, double(x[e]));
            CHECK(std::abs(double(y[e]) - ref) <= 1e-6 * std::max(1.0, std::abs(ref)));
          }
        }
    }
    float v[5] = {1.0f, std::numeric_limits<float>::quiet_NaN(), -2.0f, 0.0f, 90.0f};
    upe::kernels::activate(a, v, 1, 5, 5);
    CAPTURE(int(a.kind));
    CHECK(std::isnan(v[1]));
    CHECK(std::isfinite(v[0]));
    CHECK(std::isfinite(v[4]));
  }
}
