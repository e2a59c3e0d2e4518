// A multilayer perceptron shaped at load time: dense layers + activations.
//
// The model is immutable after create() and safe to share between threads;
// all per-call memory lives in an MlpContext owned by the caller (one per
// thread or character). run() never allocates.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "upe/aligned_buffer.hpp"
#include "upe/mlp/activation.hpp"
#include "upe/mlp/kernels/backend.hpp"
#include "upe/mlp/kernels/packing.hpp"
#include "upe/mlp/storage.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"
#include "upe/weights/half.hpp"

namespace upe {

// One dense layer as it comes from a weights file (pointers may be unaligned).
struct DenseLayerSource {
  int in = 0;
  int out = 0;
  WeightStorage storage = WeightStorage::f32;
  const void* weights = nullptr;  // out * in elements of `storage`, row-major [out][in]
  const void* bias = nullptr;     // out float32 values, or nullptr for no bias
  ActivationSpec activation;
};

class MlpContext;

class Mlp {
 public:
  static constexpr int kMaxLayers = 32;
  static constexpr int kMaxWidth = 1 << 16;

  struct Layer {
    int in = 0;
    int out = 0;
    int padded_out = 0;
    ActivationSpec activation;
    std::size_t weight_offset = 0;  // into packed_ bytes, 64-byte aligned
    std::size_t bias_offset = 0;    // into biases_, floats, 16-float aligned
  };

  Mlp() = default;
  Mlp(Mlp&&) = default;
  Mlp& operator=(Mlp&&) = default;

  // Validates shapes and values, packs the weights into the backend's layout.
  [[nodiscard]] static Status create(Span<const DenseLayerSource> layers, Mlp& out) {
    if (layers.empty()) return Status::error(ErrorCode::shape_mismatch, "MLP has no layers");
    if (layers.size() > static_cast<std::size_t>(kMaxLayers))
      return Status::error(ErrorCode::shape_mismatch, "MLP has %zu layers, the maximum is %d", layers.size(),
                           kMaxLayers);
    const WeightStorage storage = layers[0].storage;
    Mlp m;
    m.storage_ = storage;
    m.layer_count_ = static_cast<int>(layers.size());
    std::size_t weight_bytes = 0, bias_floats = 0;
    for (std::size_t i = 0; i < layers.size(); ++i) {
      const DenseLayerSource& l = layers[i];
      if (l.in <= 0 || l.out <= 0 || l.in > kMaxWidth || l.out > kMaxWidth)
        return Status::error(ErrorCode::shape_mismatch, "MLP layer %zu has shape [%d, %d]", i, l.out, l.in);
      if (i > 0 && l.in != layers[i - 1].out)
        return Status::error(ErrorCode::shape_mismatch, "MLP layer %zu takes %d inputs but layer %zu gives %d", i, l.in,
                             i - 1, layers[i - 1].out);
      if (l.storage != storage)
        return Status::error(ErrorCode::shape_mismatch, "MLP layer %zu stores %s weights, layer 0 %s", i,
                             storage_name(l.storage), storage_name(storage));
      if (l.weights == nullptr) return Status::error(ErrorCode::missing_tensor, "MLP layer %zu has no weights", i);
      Layer& dst = m.layers_[i];
      dst.in = l.in;
      dst.out = l.out;
      dst.padded_out = kernels::padded_outputs(l.out, padded_unit());
      dst.activation = l.activation;
      dst.weight_offset = weight_bytes;
      dst.bias_offset = bias_floats;
      const std::size_t bytes = static_cast<std::size_t>(dst.padded_out) *
                                static_cast<std::size_t>(packed_inputs(l.in, storage)) *
                                static_cast<std::size_t>(storage_bytes(storage));
      weight_bytes += round_up(bytes, AlignedBuffer<unsigned char>::kAlignment);
      bias_floats += round_up(static_cast<std::size_t>(dst.padded_out), 16);
      if (dst.padded_out > m.max_padded_width_) m.max_padded_width_ = dst.padded_out;
      // The input-conversion scratch (bf16_dot) holds one layer input per sample.
      if (i == 0 && static_cast<int>(round_up(static_cast<std::size_t>(l.in) + 1, 16)) > m.max_padded_width_)
        m.max_padded_width_ = static_cast<int>(round_up(static_cast<std::size_t>(l.in) + 1, 16));
      m.parameter_count_ += static_cast<std::size_t>(l.out) * static_cast<std::size_t>(l.in) +
                            (l.bias != nullptr ? static_cast<std::size_t>(l.out) : 0u);
    }
    if (!m.packed_.allocate(weight_bytes) || !m.biases_.allocate(bias_floats))
      return Status::error(ErrorCode::out_of_memory, "MLP: out of memory for %zu weight bytes and %zu biases",
                           weight_bytes, bias_floats);
    for (std::size_t i = 0; i < layers.size(); ++i) UPE_TRY(m.pack_layer(static_cast<int>(i), layers[i]));
    m.weight_bytes_ = weight_bytes;
    out = std::move(m);
    return Status::ok();
  }

  [[nodiscard]] int layer_count() const { return layer_count_; }
  [[nodiscard]] const Layer& layer(int i) const { return layers_[i]; }
  [[nodiscard]] int input_size() const { return layer_count_ > 0 ? layers_[0].in : 0; }
  [[nodiscard]] int output_size() const { return layer_count_ > 0 ? layers_[layer_count_ - 1].out : 0; }
  [[nodiscard]] int max_padded_width() const { return max_padded_width_; }
  [[nodiscard]] std::size_t parameter_count() const { return parameter_count_; }
  [[nodiscard]] std::size_t packed_weight_bytes() const { return weight_bytes_; }
  [[nodiscard]] WeightStorage storage() const { return storage_; }
  // Multiply-adds per sample (for GFLOP/s counters: 2 flops each).
  [[nodiscard]] std::size_t macs_per_sample() const {
    std::size_t macs = 0;
    for (int i = 0; i < layer_count_; ++i)
      macs += static_cast<std::size_t>(layers_[i].in) * static_cast<std::size_t>(layers_[i].out);
    return macs;
  }
  [[nodiscard]] static const char* backend_name() { return kernels::kBackendName; }

  // input: batch * input_size() floats, sample-major; output: batch * output_size().
  [[nodiscard]] inline Status run(MlpContext& ctx, Span<const float> input, Span<float> output, int batch = 1) const;

 private:
  static constexpr std::size_t round_up(std::size_t v, std::size_t a) { return (v + a - 1) / a * a; }
  // The SIMD backends pad outputs to whole panels; the scalar one still pads
  // to 16 so scratch rows stay 64-byte aligned.
  static constexpr int padded_unit() { return kernels::kPanel > 16 ? kernels::kPanel : 16; }
  // Inputs per output in the packed layout: the dot-product kernel pads an odd count.
  static constexpr int packed_inputs(int in, WeightStorage s) {
#if defined(UPE_KERNELS_HAVE_BF16_DOT)
    return s == WeightStorage::bf16_dot ? (in + 1) / 2 * 2 : in;
#else
    static_cast<void>(s);
    return in;
#endif
  }
  [[nodiscard]] static bool finite_bits(WeightStorage s, std::uint16_t v) {
    return s == WeightStorage::f16 ? f16_bits_finite(v) : bf16_bits_finite(v);
  }

  [[nodiscard]] Status pack_layer(int i, const DenseLayerSource& src) {
    Layer& l = layers_[i];
    float* bias = biases_.data() + l.bias_offset;
    for (int o = 0; o < l.out; ++o) {
      if (src.bias != nullptr) std::memcpy(&bias[o], static_cast<const unsigned char*>(src.bias) + 4 * o, 4);
      if (!std::isfinite(bias[o]))
        return Status::error(ErrorCode::non_finite, "MLP layer %d: bias %d is not finite", i, o);
    }
    unsigned char* dst = packed_.data() + l.weight_offset;
    // The source weights may sit at any address: read them byte-wise only.
    const unsigned char* w = static_cast<const unsigned char*>(src.weights);
    if (storage_ == WeightStorage::f32) {
      for (std::size_t e = 0; e < static_cast<std::size_t>(l.in) * static_cast<std::size_t>(l.out); ++e) {
        float v;
        std::memcpy(&v, w + 4 * e, 4);
        if (!std::isfinite(v))
          return Status::error(ErrorCode::non_finite, "MLP layer %d: weight %zu is not finite", i, e);
      }
      pack_as(w, l, reinterpret_cast<float*>(dst));
    } else {
      for (std::size_t e = 0; e < static_cast<std::size_t>(l.in) * static_cast<std::size_t>(l.out); ++e) {
        std::uint16_t v;
        std::memcpy(&v, w + 2 * e, 2);
        const bool finite = finite_bits(storage_, v);
        if (!finite) return Status::error(ErrorCode::non_finite, "MLP layer %d: weight %zu is not finite", i, e);
      }
#if defined(UPE_KERNELS_HAVE_BF16_DOT)
      if (storage_ == WeightStorage::bf16_dot) {
        kernels::pack_panels_pairs(w, l.out, l.in, kernels::kPanel, reinterpret_cast<std::uint16_t*>(dst));
        return Status::ok();
      }
#endif
      pack_as(w, l, reinterpret_cast<std::uint16_t*>(dst));
    }
    return Status::ok();
  }

  template <class T>
  static void pack_as(const unsigned char* w, const Layer& l, T* dst) {
    if (kernels::kPanel == 1) {
      // Row-major: copy rows, padding rows stay zero.
      std::memcpy(dst, w, sizeof(T) * static_cast<std::size_t>(l.in) * static_cast<std::size_t>(l.out));
    } else {
      kernels::pack_panels(w, l.out, l.in, kernels::kPanel, dst);
    }
  }

  friend class MlpContext;
  template <int... Sizes>
  friend class FixedMlp;

  // One layer for `batch` samples: x rows of x_stride floats, y rows of
  // y_stride; `scratch` holds batch * max_padded_width() floats (bf16_dot's
  // rounded input).
  void forward_layer(int i, const float* x, std::ptrdiff_t x_stride, int batch, float* y, std::ptrdiff_t y_stride,
                     float* scratch) const {
    const Layer& l = layers_[i];
    const float* bias = biases_.data() + l.bias_offset;
    const unsigned char* w = packed_.data() + l.weight_offset;
    // Scalar computes only real rows; SIMD computes whole panels (padding is zero).
    const int rows = kernels::kPanel == 1 ? l.out : l.padded_out;
    switch (storage_) {
      case WeightStorage::f32:
        kernels::dense<WeightStorage::f32>(reinterpret_cast<const float*>(w), bias, rows, l.in, x, x_stride, batch, y,
                                           y_stride);
        break;
      case WeightStorage::f16:
        kernels::dense<WeightStorage::f16>(reinterpret_cast<const std::uint16_t*>(w), bias, rows, l.in, x, x_stride,
                                           batch, y, y_stride);
        break;
      case WeightStorage::bf16:
        kernels::dense<WeightStorage::bf16>(reinterpret_cast<const std::uint16_t*>(w), bias, rows, l.in, x, x_stride,
                                            batch, y, y_stride);
        break;
      case WeightStorage::bf16_dot: {
        const std::uint16_t* w16 = reinterpret_cast<const std::uint16_t*>(w);
#if defined(UPE_KERNELS_HAVE_BF16_DOT)
        std::uint16_t* xh = reinterpret_cast<std::uint16_t*>(scratch);
        kernels::to_bf16_pairs(x, x_stride, batch, l.in, xh);
        kernels::dense_bf16_dot(w16, bias, rows, (l.in + 1) / 2, xh, batch, y, y_stride);
#else
        // The same arithmetic on the f32 FMA kernel: inputs rounded to bf16,
        // products of two bf16 values are exact in f32.
        for (int b = 0; b < batch; ++b)
          for (int k = 0; k < l.in; ++k) scratch[b * l.in + k] = bf16_to_f32(f32_to_bf16(x[b * x_stride + k]));
        kernels::dense<WeightStorage::bf16>(w16, bias, rows, l.in, scratch, l.in, batch, y, y_stride);
#endif
        break;
      }
    }
    kernels::activate(l.activation, y, batch, l.out, static_cast<int>(y_stride));
  }

  Layer layers_[kMaxLayers];
  int layer_count_ = 0;
  int max_padded_width_ = 0;
  WeightStorage storage_ = WeightStorage::f32;
  std::size_t parameter_count_ = 0;
  std::size_t weight_bytes_ = 0;
  AlignedBuffer<unsigned char> packed_;
  AlignedBuffer<float> biases_;
};

// Per-caller scratch for Mlp::run: two ping-pong activation buffers and one
// for a layer's converted input, sized for one model (or any model no wider)
// and a maximum batch.
class MlpContext {
 public:
  [[nodiscard]] static Status create(const Mlp& mlp, int max_batch, MlpContext& out) {
    return create_for_width(mlp.max_padded_width(), max_batch, out);
  }
  // For a context shared by several models run one after another.
  [[nodiscard]] static Status create_for_width(int max_padded_width, int max_batch, MlpContext& out) {
    if (max_batch < 1 || max_padded_width < 1)
      return Status::error(ErrorCode::invalid_argument, "MlpContext: max_batch %d and width %d must be >= 1", max_batch,
                           max_padded_width);
    MlpContext c;
    c.stride_ = max_padded_width;
    c.max_batch_ = max_batch;
    const std::size_t n = static_cast<std::size_t>(max_padded_width) * static_cast<std::size_t>(max_batch);
    if (!c.a_.allocate(n) || !c.b_.allocate(n) || !c.c_.allocate(n))
      return Status::error(ErrorCode::out_of_memory,
                           "MlpContext: out of memory for 3 x %zu floats (width %d x batch %d)", n, max_padded_width,
                           max_batch);
    out = std::move(c);
    return Status::ok();
  }
  [[nodiscard]] int max_batch() const { return max_batch_; }
  [[nodiscard]] int width() const { return stride_; }

 private:
  friend class Mlp;
  AlignedBuffer<float> a_, b_, c_;  // ping-pong activations; c_: a layer's converted input
  int stride_ = 0;
  int max_batch_ = 0;
};

namespace detail {
[[nodiscard]] inline Status check_mlp_io(const Mlp& mlp, Span<const float> input, Span<float> output, int batch) {
  if (mlp.layer_count() == 0) return Status::error(ErrorCode::invalid_argument, "MLP is empty (not loaded)");
  if (batch < 1) return Status::error(ErrorCode::invalid_argument, "MLP batch is %d", batch);
  const std::size_t need_in = static_cast<std::size_t>(batch) * static_cast<std::size_t>(mlp.input_size());
  const std::size_t need_out = static_cast<std::size_t>(batch) * static_cast<std::size_t>(mlp.output_size());
  if (input.size() != need_in)
    return Status::error(ErrorCode::size_mismatch, "MLP input holds %zu floats, expected %zu (%d x %d)", input.size(),
                         need_in, batch, mlp.input_size());
  if (output.size() != need_out)
    return Status::error(ErrorCode::size_mismatch, "MLP output holds %zu floats, expected %zu (%d x %d)", output.size(),
                         need_out, batch, mlp.output_size());
  for (std::size_t i = 0; i < need_in; ++i)
    if (!std::isfinite(input[i])) return Status::error(ErrorCode::non_finite, "MLP input %zu is not finite", i);
  return Status::ok();
}

// Finite inputs and weights can still overflow (inputs near FLT_MAX): report
// it instead of handing Inf or NaN to the next stage.
[[nodiscard]] inline Status check_mlp_output(Span<const float> output) {
  for (std::size_t i = 0; i < output.size(); ++i)
    if (!std::isfinite(output[i]))
      return Status::error(ErrorCode::non_finite, "MLP output %zu overflowed (input values too large)", i);
  return Status::ok();
}
}  // namespace detail

inline Status Mlp::run(MlpContext& ctx, Span<const float> input, Span<float> output, int batch) const {
  UPE_TRY(detail::check_mlp_io(*this, input, output, batch));
  if (ctx.stride_ < max_padded_width_ || ctx.max_batch_ < batch)
    return Status::error(ErrorCode::size_mismatch, "MlpContext is for width %d x batch %d, run needs %d x %d",
                         ctx.stride_, ctx.max_batch_, max_padded_width_, batch);
  const std::ptrdiff_t stride = ctx.stride_;
  const float* x = input.data();
  std::ptrdiff_t x_stride = layers_[0].in;
  float* bufs[2] = {ctx.a_.data(), ctx.b_.data()};
  for (int i = 0; i < layer_count_; ++i) {
    float* y = bufs[i & 1];
    forward_layer(i, x, x_stride, batch, y, stride, ctx.c_.data());
    x = y;
    x_stride = stride;
  }
  const int out_n = output_size();
  for (int b = 0; b < batch; ++b)
    std::memcpy(output.data() + static_cast<std::ptrdiff_t>(b) * out_n, x + b * x_stride,
                sizeof(float) * static_cast<std::size_t>(out_n));
  return detail::check_mlp_output(output);
}

}  // namespace upe
