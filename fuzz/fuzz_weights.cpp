// libFuzzer harness: the weights-file loader and everything built on a file
// that passed validation (tensor reads, skeleton, every MLP it names).
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "upe/mlp/load_mlp.hpp"
#include "upe/weights/weights_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // Random mutations almost never keep the file size and CRC right, which
  // would stop the fuzzer at the header. Half the inputs get both repaired
  // (chosen by the last byte) so the structural checks behind them are
  // explored; the other half exercise the header checks as they are.
  std::vector<std::uint8_t> bytes(data, data + size);
  namespace wf = upe::weights_format;
  if (size >= 64 && (data[size - 1] & 1u) != 0) {
    wf::store_u64(bytes.data() + wf::kOffFileSize, static_cast<std::uint64_t>(size));
    wf::store_u32(bytes.data() + wf::kOffChecksum, upe::detail::weights_checksum(bytes));
  }
  upe::WeightsFile file;
  if (!upe::WeightsFile::parse(bytes, file)) return 0;
  (void)file.module_kind();
  (void)file.skeleton_name();
  if (file.has_skeleton()) {
    upe::Skeleton skel;
    (void)file.skeleton(skel);
  }
  float sink = 0.0f;
  for (const upe::TensorView& t : file.tensors()) {
    if (t.element_count() > 0) sink += upe::tensor_element(t, t.element_count() - 1);
  }
  // Every network the file declares: load it and run it once on zeros.
  for (const upe::KeyValue& kv : file.values()) {
    const std::string_view suffix = ".activations";
    if (kv.key.size() <= suffix.size() || kv.key.substr(kv.key.size() - suffix.size()) != suffix) continue;
    upe::Mlp mlp;
    if (!upe::load_mlp(file, kv.key.substr(0, kv.key.size() - suffix.size()), mlp)) continue;
    if (mlp.max_padded_width() > 4096) continue;  // keep each input fast
    upe::MlpContext ctx;
    if (!upe::MlpContext::create(mlp, 2, ctx)) continue;
    std::vector<float> in(static_cast<std::size_t>(2 * mlp.input_size()), 0.5f);
    std::vector<float> out(static_cast<std::size_t>(2 * mlp.output_size()));
    if (mlp.run(ctx, in, out, 2)) sink += out[0];
  }
  volatile float keep = sink;
  (void)keep;
  return 0;
}
