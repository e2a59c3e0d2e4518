// An MLP whose layer sizes are template parameters, for modules whose shape
// never changes (the anchor side is fixed at 52 joints). Loading checks that
// the weights have exactly these shapes; the context is a plain struct with
// inline arrays, so creating one needs no heap at all.
#pragma once

#include <array>
#include <cstddef>
#include <utility>

#include "upe/mlp/mlp.hpp"

namespace upe {

template <int... Sizes>
class FixedMlp {
  static_assert(sizeof...(Sizes) >= 2, "FixedMlp needs an input size and at least one layer");
  static constexpr std::array<int, sizeof...(Sizes)> kSizes{Sizes...};

  static constexpr int padded(int n) {
    constexpr int unit = kernels::kPanel > 16 ? kernels::kPanel : 16;
    return (n + unit - 1) / unit * unit;
  }
  // As Mlp::max_padded_width(): the widest padded output, or the input + 1 rounded to 16.
  static constexpr int max_padded() {
    int m = (kSizes[0] + 1 + 15) / 16 * 16;
    for (std::size_t i = 1; i < kSizes.size(); ++i) m = padded(kSizes[i]) > m ? padded(kSizes[i]) : m;
    return m;
  }

 public:
  static constexpr int kLayers = static_cast<int>(sizeof...(Sizes)) - 1;
  static constexpr int kInput = kSizes.front();
  static constexpr int kOutput = kSizes.back();
  static constexpr int kScratchWidth = max_padded();

  template <int MaxBatch>
  struct Context {
    static_assert(MaxBatch >= 1, "MaxBatch must be >= 1");
    alignas(64) float a[static_cast<std::size_t>(MaxBatch) * kScratchWidth];
    alignas(64) float b[static_cast<std::size_t>(MaxBatch) * kScratchWidth];
    alignas(64) float c[static_cast<std::size_t>(MaxBatch) * kScratchWidth];  // a layer's converted input
  };

  // Takes a loaded dynamic Mlp and checks that its shape is exactly Sizes...
  [[nodiscard]] static Status from_mlp(Mlp&& mlp, FixedMlp& out) {
    if (mlp.layer_count() != kLayers)
      return Status::error(ErrorCode::shape_mismatch, "fixed MLP expects %d layers, the weights have %d", kLayers,
                           mlp.layer_count());
    for (int i = 0; i < kLayers; ++i) {
      const Mlp::Layer& l = mlp.layer(i);
      if (l.in != kSizes[static_cast<std::size_t>(i)] || l.out != kSizes[static_cast<std::size_t>(i) + 1])
        return Status::error(ErrorCode::shape_mismatch,
                             "fixed MLP layer %d expects [%d, %d], the weights have [%d, %d]", i,
                             kSizes[static_cast<std::size_t>(i) + 1], kSizes[static_cast<std::size_t>(i)], l.out, l.in);
    }
    out.mlp_ = std::move(mlp);
    return Status::ok();
  }

  [[nodiscard]] const Mlp& dynamic() const { return mlp_; }

  template <int MaxBatch>
  [[nodiscard]] Status run(Context<MaxBatch>& ctx, Span<const float> input, Span<float> output, int batch = 1) const {
    UPE_TRY(detail::check_mlp_io(mlp_, input, output, batch));
    if (batch > MaxBatch)
      return Status::error(ErrorCode::size_mismatch, "fixed MLP context holds %d samples, run asks %d", MaxBatch,
                           batch);
    run_layers(ctx, input.data(), batch, std::make_index_sequence<kLayers>{});
    const float* result = (kLayers % 2 == 1) ? ctx.a : ctx.b;
    for (int s = 0; s < batch; ++s)
      for (int o = 0; o < kOutput; ++o)
        output[static_cast<std::size_t>(s * kOutput + o)] = result[s * kScratchWidth + o];
    return detail::check_mlp_output(output);
  }

 private:
  template <int MaxBatch, std::size_t... I>
  void run_layers(Context<MaxBatch>& ctx, const float* input, int batch, std::index_sequence<I...>) const {
    float* bufs[2] = {ctx.a, ctx.b};
    // Layer I reads the input (I == 0) or the buffer layer I-1 wrote.
    (mlp_.forward_layer(static_cast<int>(I), I == 0 ? input : bufs[(I + 1) & 1],
                        I == 0 ? static_cast<std::ptrdiff_t>(kInput) : kScratchWidth, batch, bufs[I & 1], kScratchWidth,
                        ctx.c),
     ...);
  }

  Mlp mlp_;
};

}  // namespace upe
