// Weights file format v1: the Python-written fixtures in tests/data/weights
// (weights_format/make_fixtures.py), targeted corruptions of them, a
// brute-force robustness pass (run under ASan/UBSan), the MLP convention and
// the half-precision conversions against numpy.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "upe/weights/crc32.hpp"
#include "upe/weights/format.hpp"
#include "upe/weights/half.hpp"
#include "upe/weights/mlp_layout.hpp"
#include "upe/weights/read_file.hpp"
#include "upe/weights/weights_file.hpp"

// Failed CHECKs print error names rather than numbers.
namespace doctest {
template <>
struct StringMaker<upe::ErrorCode> {
  static String convert(upe::ErrorCode c) { return upe::error_code_name(c); }
};
}  // namespace doctest

namespace {

namespace wf = upe::weights_format;
using Bytes = std::vector<uint8_t>;

std::string fixture_path(const char* name) { return std::string(UPE_TEST_DATA_DIR) + "/weights/" + name; }

Bytes load(const char* name) {
  Bytes b;
  const upe::Status s = upe::read_file_bytes(fixture_path(name).c_str(), b);
  INFO(s.message());
  REQUIRE(s.is_ok());
  return b;
}

upe::ErrorCode parse_code(const Bytes& b) {
  upe::WeightsFile f;
  return upe::WeightsFile::parse(b, f).code();
}

upe::WeightsFile parse_ok(const Bytes& b) {
  upe::WeightsFile f;
  const upe::Status s = upe::WeightsFile::parse(b, f);
  INFO(s.message());
  REQUIRE(s.is_ok());
  return f;
}

// ---- byte surgery: edit a valid file, then recompute its checksum so the
// structural check under test is what fails.

void fix_crc(Bytes& b) { wf::store_u32(b.data() + wf::kOffChecksum, upe::detail::weights_checksum(b)); }

struct SectionPos {
  std::size_t entry;  // offset of the section-table entry
  std::size_t offset, size;
};

SectionPos find_section(const Bytes& b, uint32_t tag) {
  const uint32_t count = wf::load_u32(b.data() + wf::kOffSectionCount);
  const auto table = static_cast<std::size_t>(wf::load_u64(b.data() + wf::kOffSectionTable));
  for (uint32_t i = 0; i < count; ++i) {
    const std::size_t e = table + i * wf::kSectionEntrySize;
    if (wf::load_u32(b.data() + e) == tag)
      return {e, static_cast<std::size_t>(wf::load_u64(b.data() + e + 8)),
              static_cast<std::size_t>(wf::load_u64(b.data() + e + 16))};
  }
  FAIL("section not found");
  return {};
}

std::size_t tensor_entry(const Bytes& b, std::string_view name) {
  const SectionPos t = find_section(b, wf::kTagTensors);
  const uint32_t count = wf::load_u32(b.data() + t.offset);
  const uint32_t entry_size = wf::load_u32(b.data() + t.offset + 4);
  for (uint32_t i = 0; i < count; ++i) {
    const std::size_t e = t.offset + wf::kTensorTableHeaderSize + i * entry_size;
    if (std::string_view(reinterpret_cast<const char*>(b.data() + e)) == name) return e;
  }
  FAIL("tensor not found");
  return 0;
}

std::size_t payload_of(const Bytes& b, std::string_view name) {
  return static_cast<std::size_t>(wf::load_u64(b.data() + tensor_entry(b, name) + wf::kOffTensorOffset));
}

std::size_t find_text(const Bytes& b, std::string_view text) {
  const auto it = std::search(b.begin(), b.end(), text.begin(), text.end());
  REQUIRE(it != b.end());
  return static_cast<std::size_t>(it - b.begin());
}

void put_u32(Bytes& b, std::size_t at, uint32_t v) { wf::store_u32(b.data() + at, v); }
void put_u64(Bytes& b, std::size_t at, uint64_t v) { wf::store_u64(b.data() + at, v); }

// Applies `edit` to a copy of `base`, fixes the checksum and returns the parse code.
template <class Edit>
upe::ErrorCode edited_code(const Bytes& base, Edit edit) {
  Bytes b = base;
  edit(b);
  fix_crc(b);
  upe::WeightsFile f;
  return upe::WeightsFile::parse(b, f).code();
}

// ---- a plain f32 reference MLP (the real evaluator lives elsewhere).

float activate(upe::Activation a, float p, float x) {
  switch (a) {
    case upe::Activation::linear:
      return x;
    case upe::Activation::relu:
      return x > 0 ? x : 0.0f;
    case upe::Activation::leaky_relu:
      return x > 0 ? x : p * x;
    case upe::Activation::tanh:
      return std::tanh(x);
    case upe::Activation::sigmoid:
      return 1.0f / (1.0f + std::exp(-x));
    case upe::Activation::silu:
      return x / (1.0f + std::exp(-x));
    case upe::Activation::elu:
      return x > 0 ? x : p * (std::exp(x) - 1.0f);
  }
  return x;
}

std::vector<float> mlp_forward(const upe::MlpLayout& net, std::vector<float> h) {
  for (const upe::MlpLayerLayout& l : net.layers) {
    std::vector<float> next(l.out);
    for (uint32_t o = 0; o < l.out; ++o) {
      float acc = upe::tensor_element(*l.bias, o);
      for (uint32_t i = 0; i < l.in; ++i) acc += upe::tensor_element(*l.weight, uint64_t{o} * l.in + i) * h[i];
      next[o] = activate(l.activation.kind, l.activation.param, acc);
    }
    h = std::move(next);
  }
  return h;
}

// Touches everything a successful parse exposes, so ASan sees any bad view.
float consume(const upe::WeightsFile& f) {
  float sum = 0;
  for (const upe::TensorView& t : f.tensors()) {
    const uint64_t n = t.element_count();
    for (uint64_t i = 0; i < n; ++i) sum += upe::tensor_element(t, i);
    CHECK(f.find_tensor(t.name) != nullptr);
  }
  for (const upe::NamedVector& v : f.norms())
    for (uint32_t i = 0; i < v.count; ++i) sum += v[i];
  for (const upe::KeyValue& kv : f.values()) sum += static_cast<float>(kv.key.size() + kv.value.size());
  sum += static_cast<float>(f.module_kind().size() + f.skeleton_name().size());
  upe::Skeleton s;
  if (f.has_skeleton()) CHECK(f.skeleton(s).is_ok());
  upe::MlpLayout layout;
  (void)upe::check_mlp_chain(f, "mlp", layout);
  return sum;
}

uint64_t next_random(uint64_t& state) {  // xorshift64*: reproducible across platforms
  state ^= state >> 12;
  state ^= state << 25;
  state ^= state >> 27;
  return state * 0x2545F4914F6CDD1Dull;
}

// Random edits (mostly in the header, table and metadata, where the parser
// looks) and truncations, each followed by a fixed-up size and checksum.
// Returns how many mutants still parsed; those are fully read by consume().
int fuzz_with_valid_checksum(const Bytes& base, uint64_t& rng, int iterations) {
  const std::size_t meta_end = find_section(base, wf::kTagData).offset;
  const uint8_t interesting[] = {0x00, 0xFF, 0x7F, 0x80, 0x40, 0x01};
  int accepted = 0;
  for (int iter = 0; iter < iterations; ++iter) {
    Bytes b = base;
    const int edits = 1 + static_cast<int>(next_random(rng) % 4);
    for (int k = 0; k < edits; ++k) {
      const uint64_t r = next_random(rng);
      const std::size_t at = (r & 3) != 0 ? (r >> 8) % meta_end : (r >> 8) % b.size();
      b[at] = (r & 16) != 0 ? interesting[(r >> 40) % 6] : static_cast<uint8_t>(r >> 48);
    }
    if ((next_random(rng) & 7) == 0) {  // exact-size copy so ASan sees reads past the end
      b = Bytes(b.begin(), b.begin() + static_cast<std::ptrdiff_t>(next_random(rng) % b.size()));
      if (b.size() >= wf::kHeaderSize) put_u64(b, wf::kOffFileSize, b.size());
    }
    if (b.size() >= wf::kHeaderSize) fix_crc(b);
    upe::WeightsFile f;
    const upe::Status s = upe::WeightsFile::parse(b, f);
    if (s.is_ok()) {
      ++accepted;
      (void)consume(f);
    } else {
      CHECK(std::strlen(s.message()) > 0);
    }
  }
  return accepted;
}

}  // namespace

TEST_SUITE("weights_format") {
  TEST_CASE("weights: crc32 matches zlib") {
    const char* text = "123456789";
    CHECK(upe::crc32({reinterpret_cast<const uint8_t*>(text), 9}) == 0xCBF43926u);
    Bytes data(1000);
    for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<uint8_t>(i * 7 + 3);
    const uint32_t whole = upe::crc32(data);
    for (std::size_t split : {1u, 7u, 8u, 9u, 500u, 999u})
      CHECK(upe::crc32_update(upe::crc32_update(0, data.data(), split), data.data() + split, data.size() - split) ==
            whole);
  }

  TEST_CASE("weights: every fixture with a corruption fails with its specific error") {
    struct Case {
      const char* file;
      bool mlp_check;  // parse succeeds; check_mlp_chain fails
      upe::ErrorCode code;
    };
    const Case cases[] = {
        {"bad_truncated.upew", false, upe::ErrorCode::truncated},
        {"bad_checksum.upew", false, upe::ErrorCode::bad_checksum},
        {"bad_magic.upew", false, upe::ErrorCode::bad_magic},
        {"bad_future_major.upew", false, upe::ErrorCode::unsupported_version},
        {"bad_offset_out_of_bounds.upew", false, upe::ErrorCode::truncated},
        {"bad_misaligned_offset.upew", false, upe::ErrorCode::misaligned},
        {"bad_layer_shape.upew", true, upe::ErrorCode::shape_mismatch},
        {"bad_nan_weight.upew", false, upe::ErrorCode::non_finite},
        {"bad_big_endian.upew", false, upe::ErrorCode::wrong_endianness},
        {"bad_unknown_required_section.upew", false, upe::ErrorCode::unknown_required_section},
    };
    for (const Case& c : cases) {
      const std::string file = c.file;
      CAPTURE(file);
      const Bytes b = load(c.file);
      upe::WeightsFile f;
      upe::Status s = upe::WeightsFile::parse(b, f);
      if (c.mlp_check) {
        REQUIRE(s.is_ok());
        s = upe::check_mlp_chain(f, "mlp");
      }
      INFO(s.message());
      CHECK(s.code() == c.code);
    }
    // Messages name the culprit.
    upe::WeightsFile f;
    CHECK(std::string(upe::WeightsFile::parse(load("bad_nan_weight.upew"), f).message()).find("mlp.1.weight") !=
          std::string::npos);
    CHECK(std::string(upe::WeightsFile::parse(load("bad_misaligned_offset.upew"), f).message()).find("mlp.2.weight") !=
          std::string::npos);
  }

  TEST_CASE("weights: valid MLP fixtures load in every dtype with their metadata") {
    const char* files[] = {"mlp_f32.upew", "mlp_f16.upew", "mlp_bf16.upew", "ok_unknown_optional_section.upew",
                           "ok_future_minor.upew"};
    const upe::DType dtypes[] = {upe::DType::f32, upe::DType::f16, upe::DType::bf16, upe::DType::f32, upe::DType::f32};
    for (int k = 0; k < 5; ++k) {
      const std::string file = files[k];
      CAPTURE(file);
      const Bytes b = load(files[k]);
      const upe::WeightsFile f = parse_ok(b);
      CHECK(f.module_kind() == "topology");
      CHECK(f.skeleton_name() == "test_biped");
      CHECK(f.core_id() == 0x0123456789ABCDEFull);
      CHECK(f.version_major() == 1);
      CHECK(f.version_minor() == (k == 4 ? 7 : 0));
      CHECK(f.value("mlp.activations") == "relu leaky_relu:0.2 linear");
      CHECK(f.has_value("description"));
      CHECK_FALSE(f.has_value("nope"));
      CHECK(f.value("nope").empty());
      REQUIRE(f.tensors().size() == 6);
      CHECK(f.find_tensor("mlp.3.weight") == nullptr);
      const upe::TensorView* w0 = f.find_tensor("mlp.0.weight");
      REQUIRE(w0 != nullptr);
      CHECK(w0->dtype == dtypes[k]);
      CHECK(w0->rank == 2);
      CHECK(w0->shape[0] == 16);
      CHECK(w0->shape[1] == 12);
      CHECK(w0->element_count() == 192);
      CHECK(f.find_tensor("mlp.0.bias")->dtype == upe::DType::f32);  // biases stay f32
      for (const upe::TensorView& t : f.tensors())
        CHECK(static_cast<std::size_t>(t.data - b.data()) % wf::kPayloadAlign == 0);

      upe::MlpLayout layout;
      const upe::Status s = upe::check_mlp_chain(f, "mlp", layout);
      INFO(s.message());
      REQUIRE(s.is_ok());
      REQUIRE(layout.layers.size() == 3);
      CHECK(layout.input_size == 12);
      CHECK(layout.output_size == 5);
      CHECK(layout.layers[0].activation.kind == upe::Activation::relu);
      CHECK(layout.layers[1].activation.kind == upe::Activation::leaky_relu);
      CHECK(layout.layers[1].activation.param == 0.2f);
      CHECK(layout.layers[2].activation.kind == upe::Activation::linear);

      const upe::NamedVector* mean = f.find_norm("input_mean");
      REQUIRE(mean != nullptr);
      CHECK(mean->count == 12);
      REQUIRE(f.find_norm("input_std") != nullptr);
      std::vector<float> std_dev(12);
      REQUIRE(f.find_norm("input_std")->copy_to(std_dev).is_ok());
      for (float v : std_dev) CHECK(v >= 1.0f);
      CHECK(f.find_norm("missing") == nullptr);

      REQUIRE(f.has_skeleton());
      upe::Skeleton sk;
      REQUIRE(f.skeleton(sk).is_ok());
      REQUIRE(sk.joint_count() == 5);
      CHECK(sk.names[3] == "left_leg");
      CHECK(sk.parents[4] == 0);
      CHECK(sk.rest_translations[2].z == 0.05f);
      CHECK(sk.rest_rotations[1].w == doctest::Approx(std::sqrt(0.5)));
      CHECK(sk.rest_rotations[1].y == doctest::Approx(std::sqrt(0.5)));
      CHECK(sk.rest_rotations[3].x == 1.0f);
    }
  }

  TEST_CASE("weights: 16-bit fixtures hold exactly the C++ rounding of the f32 weights") {
    const Bytes b32 = load("mlp_f32.upew");
    const upe::WeightsFile f32 = parse_ok(b32);
    for (const char* name : {"mlp_f16.upew", "mlp_bf16.upew"}) {
      const std::string file = name;
      CAPTURE(file);
      const Bytes b16 = load(name);
      const upe::WeightsFile f16 = parse_ok(b16);
      for (const upe::TensorView& t : f32.tensors()) {
        const upe::TensorView* u = f16.find_tensor(t.name);
        REQUIRE(u != nullptr);
        for (uint64_t i = 0; i < t.element_count(); ++i) {
          const float x = upe::tensor_element(t, i);
          const float expect = u->dtype == upe::DType::f32   ? x
                               : u->dtype == upe::DType::f16 ? upe::f16_to_f32(upe::f32_to_f16(x))
                                                             : upe::bf16_to_f32(upe::f32_to_bf16(x));
          REQUIRE(upe::float_bits(upe::tensor_element(*u, i)) == upe::float_bits(expect));
        }
      }
    }
  }

  TEST_CASE("weights: MLP fixtures reproduce the numpy reference outputs") {
    for (const char* dtype : {"f32", "f16", "bf16"}) {
      const std::string type = dtype;
      CAPTURE(type);
      const Bytes wb = load((std::string("mlp_") + dtype + ".upew").c_str());
      const Bytes ib = load((std::string("mlp_") + dtype + "_io.upew").c_str());
      const upe::WeightsFile w = parse_ok(wb);
      const upe::WeightsFile io = parse_ok(ib);
      upe::MlpLayout net;
      REQUIRE(upe::check_mlp_chain(w, "mlp", net).is_ok());
      const upe::TensorView* in = io.find_tensor("input");
      const upe::TensorView* expected = io.find_tensor("expected");
      REQUIRE(in != nullptr);
      REQUIRE(expected != nullptr);
      REQUIRE(in->shape[1] == net.input_size);
      REQUIRE(expected->shape[1] == net.output_size);
      REQUIRE(in->shape[0] == expected->shape[0]);
      for (uint32_t r = 0; r < in->shape[0]; ++r) {
        std::vector<float> x(net.input_size);
        for (uint32_t i = 0; i < net.input_size; ++i) x[i] = upe::tensor_element(*in, uint64_t{r} * net.input_size + i);
        const std::vector<float> y = mlp_forward(net, x);
        for (uint32_t o = 0; o < net.output_size; ++o) {
          const float e = upe::tensor_element(*expected, uint64_t{r} * net.output_size + o);
          CHECK(std::abs(y[o] - e) <= 1e-5f + 1e-5f * std::abs(e));
        }
      }
    }
  }

  TEST_CASE("weights: Python -> C++ round trip of names, shapes, dtypes, values and metadata") {
    const Bytes b = load("roundtrip.upew");
    const upe::WeightsFile f = parse_ok(b);
    CHECK(f.module_kind() == "preset");
    CHECK(f.skeleton_name() == "tripod \xC3\xA9t\xC3\xA9");
    CHECK(f.core_id() == 0xFEDCBA9876543210ull);
    CHECK(f.value("unicode") == "na\xC3\xAFve \xE2\x98\x83 \xE6\x97\xA5\xE6\x9C\xAC");
    CHECK(f.has_value("empty"));
    CHECK(f.value("empty").empty());
    CHECK(f.values().size() == 3);

    struct Expect {
      const char* name;
      upe::DType dtype;
      uint32_t rank;
      uint32_t shape[4];
      bool tenths;  // k*0.1-0.3 (times `scale`); otherwise ((k%17)-8)*0.25
      double scale;
    };
    const Expect expect[] = {
        {"a.rank1", upe::DType::f32, 1, {7, 0, 0, 0}, true, 1.0},
        {"b.weight", upe::DType::f16, 2, {3, 5, 0, 0}, false, 1.0},
        {"c.weight", upe::DType::bf16, 3, {2, 3, 4, 0}, false, 1.0},
        {"d.rank4", upe::DType::f32, 4, {2, 1, 3, 2}, true, 1.0},
        {"e.half", upe::DType::f16, 1, {65, 0, 0, 0}, true, 1.0},
        {"f.brain", upe::DType::bf16, 1, {33, 0, 0, 0}, true, 7.0},
    };
    REQUIRE(f.tensors().size() == 6);
    for (std::size_t k = 0; k < 6; ++k) {
      const Expect& e = expect[k];
      const std::string name = e.name;
      CAPTURE(name);
      const upe::TensorView& t = f.tensors()[k];  // writers sort by name
      CHECK(t.name == e.name);
      CHECK(f.find_tensor(e.name) == &t);
      CHECK(t.dtype == e.dtype);
      REQUIRE(t.rank == e.rank);
      for (int d = 0; d < 4; ++d) CHECK(t.shape[d] == e.shape[d]);
      std::vector<float> values(t.element_count());
      REQUIRE(upe::tensor_to_f32(t, values).is_ok());
      for (std::size_t i = 0; i < values.size(); ++i) {
        // volatile: a fused multiply-add (-march=native, FP contraction) would not match numpy's rounding.
        volatile double tenth = static_cast<double>(i) * 0.1;
        volatile double shifted = tenth - 0.3;
        const float x = e.tenths ? static_cast<float>(shifted * e.scale)
                                 : static_cast<float>((static_cast<int>(i % 17) - 8) * 0.25);
        const float stored = t.dtype == upe::DType::f32   ? x
                             : t.dtype == upe::DType::f16 ? upe::f16_to_f32(upe::f32_to_f16(x))
                                                          : upe::bf16_to_f32(upe::f32_to_bf16(x));
        CHECK(upe::float_bits(values[i]) == upe::float_bits(stored));
      }
      std::vector<float> wrong(values.size() + 1);
      CHECK(upe::tensor_to_f32(t, wrong).code() == upe::ErrorCode::size_mismatch);
    }

    const upe::NamedVector* mean = f.find_norm("input_mean");
    REQUIRE(mean != nullptr);
    REQUIRE(mean->count == 3);
    CHECK((*mean)[0] == 1.5f);
    CHECK((*mean)[1] == -2.25f);
    CHECK((*mean)[2] == 3.0f);
    REQUIRE(f.find_norm("output_std") != nullptr);
    CHECK((*f.find_norm("output_std"))[0] == 0.5f);

    upe::Skeleton s;
    REQUIRE(f.skeleton(s).is_ok());
    REQUIRE(s.joint_count() == 3);
    CHECK(s.names[2] == "b");
    CHECK(s.parents[2] == 1);
    CHECK(s.rest_translations[1] == glm::vec3(1, 2, 3));
    CHECK(s.rest_translations[2] == glm::vec3(-0.5f, 0.25f, 0.125f));
    CHECK(s.rest_rotations[1] == glm::quat(0, 0, 0, 1));
    CHECK(s.rest_rotations[2] == glm::quat(0.5f, 0.5f, 0.5f, 0.5f));

    upe::WeightsFile no_skeleton = parse_ok(load("mlp_f32_io.upew"));
    CHECK_FALSE(no_skeleton.has_skeleton());
    CHECK(no_skeleton.skeleton(s).code() == upe::ErrorCode::bad_skeleton);
  }

  TEST_CASE("weights: header and section table checks") {
    const Bytes base = load("mlp_f32.upew");
    using E = upe::ErrorCode;
    CHECK(parse_code(Bytes()) == E::truncated);
    CHECK(parse_code(Bytes(base.begin(), base.begin() + 63)) == E::truncated);
    Bytes longer = base;
    longer.push_back(0);
    CHECK(parse_code(longer) == E::bad_section);  // trailing bytes
    CHECK(edited_code(base, [](Bytes& b) { put_u32(b, 8, 0x11223344); }) == E::bad_magic);
    CHECK(edited_code(base, [](Bytes& b) { b[12] = 0; }) == E::unsupported_version);  // major 0
    CHECK(edited_code(base, [](Bytes& b) { b[14] = 9; }) == E::ok);                   // any minor
    CHECK(edited_code(base, [](Bytes& b) { put_u32(b, 20, 0); }) == E::bad_section);
    CHECK(edited_code(base, [](Bytes& b) { put_u32(b, 20, 65); }) == E::bad_section);
    CHECK(edited_code(base, [](Bytes& b) { put_u32(b, 20, 1000); }) == E::bad_section);
    CHECK(edited_code(base, [](Bytes& b) { put_u64(b, 32, 68); }) == E::misaligned);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, 32, base.size()); }) == E::truncated);
    CHECK(edited_code(base, [](Bytes& b) { put_u64(b, 32, ~uint64_t{0} - 7); }) == E::truncated);
    CHECK(edited_code(base, [](Bytes& b) { put_u64(b, 32, 0); }) != E::ok);  // table inside the header

    const SectionPos modl = find_section(base, wf::kTagModule);
    const SectionPos norm = find_section(base, wf::kTagNorms);
    const SectionPos kval = find_section(base, wf::kTagValues);
    const SectionPos data = find_section(base, wf::kTagData);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, modl.entry + 8, modl.offset + 4); }) == E::misaligned);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, data.entry + 8, data.offset + 8); }) == E::misaligned);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, modl.entry + 16, base.size()); }) == E::truncated);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, modl.entry + 16, ~uint64_t{0}); }) == E::truncated);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, norm.entry + 8, modl.offset); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, kval.entry, wf::kTagNorms); }) == E::bad_section);  // twice
    CHECK(edited_code(base, [&](Bytes& b) {
            put_u32(b, modl.entry, wf::fourcc("XMOD"));
            put_u32(b, modl.entry + 4, 0);
          }) == E::bad_section);  // MODL missing (the renamed section is skipped)
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, modl.entry, wf::fourcc("XMOD")); }) ==
          E::unknown_required_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, modl.entry + 16, 7); }) == E::bad_section);  // MODL cut
  }

  TEST_CASE("weights: tensor table checks") {
    const Bytes base = load("mlp_f32.upew");
    using E = upe::ErrorCode;
    const std::size_t w1 = tensor_entry(base, "mlp.1.weight");
    const std::size_t b0 = tensor_entry(base, "mlp.0.bias");
    const SectionPos tens = find_section(base, wf::kTagTensors);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, w1 + wf::kOffTensorDType, 7); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, w1 + wf::kOffTensorRank, 0); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, w1 + wf::kOffTensorRank, 5); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, w1 + wf::kOffTensorShape + 8, 1); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, w1 + wf::kOffTensorShape, 0); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, w1 + wf::kOffTensorByteSize, 1020); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) {
            put_u32(b, w1 + wf::kOffTensorRank, 4);
            for (int d = 0; d < 4; ++d) put_u32(b, w1 + wf::kOffTensorShape + 4 * d, 0xFFFFFFFFu);
          }) == E::bad_tensor);  // element count overflows 64 bits
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, w1 + wf::kOffTensorOffset, ~uint64_t{63}); }) == E::truncated);
    CHECK(edited_code(base, [&](Bytes& b) { put_u64(b, w1 + wf::kOffTensorOffset, 64); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) {
            put_u64(b, w1 + wf::kOffTensorOffset, payload_of(base, "mlp.0.weight"));
          }) == E::bad_tensor);  // overlapping payloads
    CHECK(edited_code(base, [&](Bytes& b) { std::memcpy(b.data() + b0, "mlp.0.weight", 12); }) == E::bad_tensor);
    CHECK(edited_code(base, [&](Bytes& b) { b[b0] = 0; }) == E::bad_tensor);         // empty name
    CHECK(edited_code(base, [&](Bytes& b) { b[b0 + 40] = 'x'; }) == E::bad_tensor);  // junk after the NUL
    CHECK(edited_code(base, [&](Bytes& b) { std::memset(b.data() + b0, 'a', 64); }) == E::bad_tensor);  // no NUL
    CHECK(edited_code(base, [&](Bytes& b) { b[b0 + 1] = 0xFF; }) == E::bad_tensor);                     // not UTF-8
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, tens.offset, 0xFFFFFFFFu); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, tens.offset + 4, 100); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, tens.offset + 4, 112); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, tens.offset, 5); }) == E::ok);  // fewer tensors: still valid
    // Non-finite values in each dtype.
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, payload_of(base, "mlp.2.bias"), 0x7F800000u); }) ==
          E::non_finite);
    const Bytes half = load("mlp_f16.upew");
    CHECK(edited_code(half, [&](Bytes& b) {
            b[payload_of(half, "mlp.0.weight") + 1] = 0x7C;
            b[payload_of(half, "mlp.0.weight")] = 0;
          }) == E::non_finite);
    const Bytes brain = load("mlp_bf16.upew");
    CHECK(edited_code(brain, [&](Bytes& b) {
            b[payload_of(brain, "mlp.0.weight")] = 0x80;
            b[payload_of(brain, "mlp.0.weight") + 1] = 0x7F;
          }) == E::non_finite);
  }

  TEST_CASE("weights: metadata section checks") {
    const Bytes base = load("mlp_f32.upew");
    using E = upe::ErrorCode;
    const SectionPos skel = find_section(base, wf::kTagSkeleton);
    const SectionPos norm = find_section(base, wf::kTagNorms);
    const SectionPos kval = find_section(base, wf::kTagValues);
    const SectionPos modl = find_section(base, wf::kTagModule);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, modl.offset + 8, 0); }) == E::bad_section);  // empty kind
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, modl.offset + 8, 0xFFFFFFF0u); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, skel.offset, 0xFFFFFFFFu); }) == E::too_many_joints);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, skel.offset, 1000); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, skel.offset, 0); }) == E::bad_skeleton);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, skel.offset + 4 + 4, 3); }) == E::bad_skeleton);  // parent order
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, skel.offset + 4 + 20, 0x7FC00000u); }) == E::non_finite);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, skel.offset + 4 + 20 + 60, 0x40000000u); }) ==
          E::bad_skeleton);  // rotation not unit
    CHECK(edited_code(base, [&](Bytes& b) { b[find_text(base, "left_leg") + 1] = 0xC0; }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { std::memcpy(b.data() + find_text(base, "head"), "hips", 4); }) ==
          E::bad_skeleton);  // duplicate joint name
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, norm.offset, 0x10000000u); }) == E::bad_section);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, find_text(base, "input_std") + 9 + 4, 0xFF800000u); }) ==
          E::non_finite);
    CHECK(edited_code(base, [&](Bytes& b) { put_u32(b, kval.offset, 3); }) == E::bad_section);  // runs past the end
    CHECK(edited_code(base, [&](Bytes& b) { b[find_text(base, "description") + 3] = 0; }) == E::bad_section);  // NUL
    CHECK(edited_code(base, [&](Bytes& b) {
            std::memcpy(b.data() + find_text(base, "description"), "mlp.activa", 10);
          }) == E::ok);  // "mlp.activan" is just another key
  }

  TEST_CASE("weights: MLP chain checks") {
    const Bytes base = load("mlp_f32.upew");
    using E = upe::ErrorCode;
    auto chain_code = [&](auto edit) {
      Bytes b = base;
      edit(b);
      fix_crc(b);
      upe::WeightsFile f;
      REQUIRE(upe::WeightsFile::parse(b, f).is_ok());
      return upe::check_mlp_chain(f, "mlp").code();
    };
    const std::size_t acts = find_text(base, "relu leaky_relu:0.2 linear");
    CHECK(chain_code([](Bytes&) {}) == E::ok);
    CHECK(chain_code([&](Bytes& b) { b[tensor_entry(base, "mlp.1.bias") + 6] = 'x'; }) == E::missing_tensor);
    CHECK(chain_code([&](Bytes& b) { b[tensor_entry(base, "mlp.1.weight") + 4] = 'x'; }) == E::missing_tensor);  // gap
    CHECK(chain_code([&](Bytes& b) { b[tensor_entry(base, "mlp.0.weight") + 4] = 'x'; }) == E::missing_tensor);
    CHECK(chain_code([&](Bytes& b) { b[find_text(base, "mlp.activations") + 14] = 'z'; }) == E::missing_tensor);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts + 20, "lineax", 6); }) == E::parse_error);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts + 20, "      ", 6); }) == E::shape_mismatch);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts + 20, "tanh  ", 6); }) == E::ok);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts + 20, "relu r", 6); }) == E::shape_mismatch);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts + 16, "0.x", 3); }) == E::parse_error);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts, "relu", 4); }) == E::ok);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts, "elu ", 4); }) == E::ok);
    CHECK(chain_code([&](Bytes& b) { std::memcpy(b.data() + acts, "silu", 4); }) == E::ok);
    CHECK(chain_code([&](Bytes& b) {  // a bias stored as a rank-2 [16, 1] tensor
            const std::size_t e = tensor_entry(base, "mlp.0.bias");
            put_u32(b, e + wf::kOffTensorRank, 2);
            put_u32(b, e + wf::kOffTensorShape + 4, 1);
          }) == E::shape_mismatch);
    upe::WeightsFile f = parse_ok(base);
    CHECK(upe::check_mlp_chain(f, "encoder").code() == E::missing_tensor);
    CHECK(upe::check_mlp_chain(f, "mlp.0").code() == E::missing_tensor);

    upe::ActivationSpec a{};
    CHECK(upe::parse_activation("leaky_relu", a).is_ok());
    CHECK(a.param == 0.01f);
    CHECK(upe::parse_activation("elu:0.5", a).is_ok());
    CHECK(a.kind == upe::Activation::elu);
    CHECK(a.param == 0.5f);
    CHECK(upe::parse_activation("relu:1", a).code() == E::parse_error);
    CHECK(upe::parse_activation("leaky_relu:", a).code() == E::parse_error);
    CHECK(upe::parse_activation("leaky_relu:inf", a).code() == E::parse_error);
    CHECK(upe::parse_activation("leaky_relu:0.1x", a).code() == E::parse_error);
    CHECK(upe::parse_activation("gelu", a).code() == E::parse_error);
  }

  TEST_CASE("weights: robustness: every truncation and random damage fail cleanly") {
    const Bytes base = load("mlp_f32.upew");
    // Exact-size copies, so ASan flags any read past the end.
    for (std::size_t len = 0; len < base.size(); ++len) {
      const Bytes cut(base.begin(), base.begin() + static_cast<std::ptrdiff_t>(len));
      REQUIRE(parse_code(cut) == upe::ErrorCode::truncated);
    }
    uint64_t rng = 0x9E3779B97F4A7C15ull;
    // Raw damage: the checksum (or an earlier header check) must catch it.
    for (int iter = 0; iter < 400; ++iter) {
      Bytes b = base;
      const std::size_t at = next_random(rng) % b.size();
      b[at] ^= static_cast<uint8_t>(1 + next_random(rng) % 255);
      upe::WeightsFile f;
      const upe::Status s = upe::WeightsFile::parse(b, f);
      CHECK_FALSE(s.is_ok());
    }
    // Damage with a recomputed checksum: the structural checks alone must keep
    // every view in bounds, for files exercising each dtype and section.
    for (const char* name : {"mlp_f32.upew", "mlp_bf16.upew", "roundtrip.upew"}) {
      const int accepted = fuzz_with_valid_checksum(load(name), rng, 4000);
      MESSAGE(std::string(name) << ": mutations accepted as valid files: " << accepted << " / 4000");
    }
  }

  TEST_CASE("weights: half conversions match numpy bit for bit") {
    const Bytes table = load("half_f16_to_f32.bin");
    REQUIRE(table.size() == 65536 * 4);
    for (uint32_t h = 0; h < 65536; ++h) {
      const uint32_t got = upe::float_bits(upe::f16_to_f32(static_cast<uint16_t>(h)));
      if (got != wf::load_u32(table.data() + 4 * h)) {
        CAPTURE(h);
        REQUIRE(got == wf::load_u32(table.data() + 4 * h));
      }
    }
    const Bytes samples = load("half_f32_samples.bin");
    const uint32_t n = wf::load_u32(samples.data());
    REQUIRE(samples.size() == 4 + std::size_t{n} * 8);
    const uint8_t* in = samples.data() + 4;
    const uint8_t* f16 = in + 4 * std::size_t{n};
    const uint8_t* bf16 = f16 + 2 * std::size_t{n};
    int f16_bad = 0, bf16_bad = 0;
    for (uint32_t i = 0; i < n; ++i) {
      const float x = upe::bits_to_float(wf::load_u32(in + 4 * i));
      f16_bad += upe::f32_to_f16(x) != wf::load_u16(f16 + 2 * i);
      bf16_bad += upe::f32_to_bf16(x) != wf::load_u16(bf16 + 2 * i);
    }
    CHECK(n > 5000);
    CHECK(f16_bad == 0);
    CHECK(bf16_bad == 0);
    // 16 -> 32 -> 16 is the identity for every non-NaN pattern.
    for (uint32_t h = 0; h < 65536; ++h) {
      const auto v = static_cast<uint16_t>(h);
      if (upe::f16_bits_finite(v) || (v & 0x3FFu) == 0) REQUIRE(upe::f32_to_f16(upe::f16_to_f32(v)) == v);
      if (upe::bf16_bits_finite(v) || (v & 0x7Fu) == 0) REQUIRE(upe::f32_to_bf16(upe::bf16_to_f32(v)) == v);
    }
    CHECK(upe::f32_to_f16(65520.0f) == 0x7C00);
    CHECK(upe::f32_to_f16(65519.0f) == 0x7BFF);
    CHECK(upe::f32_to_bf16(1.0f + 1.0f / 256.0f) == 0x3F80);  // tie to even
    CHECK(upe::f32_to_bf16(std::nanf("")) != 0x7F80);
  }

  TEST_CASE("weights: read_file_bytes reports the path") {
    Bytes b = {1, 2, 3};
    const upe::Status s = upe::read_file_bytes("/nonexistent/dir/x.upew", b);
    CHECK(s.code() == upe::ErrorCode::io_error);
    CHECK(std::string(s.message()).find("/nonexistent/dir/x.upew") != std::string::npos);
    CHECK(b.size() == 3);  // untouched on failure
    CHECK(upe::read_file_bytes(nullptr, b).code() == upe::ErrorCode::invalid_argument);
  }
}
