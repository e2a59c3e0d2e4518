// The MLP loaded from weights files against outputs computed by numpy
// (weights_format/make_fixtures.py, float64 from the stored weights).
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "upe/mlp/load_mlp.hpp"
#include "upe/weights/read_file.hpp"

namespace {

const std::string kDir = std::string(UPE_TEST_DATA_DIR) + "/weights/";

struct Loaded {
  std::vector<std::uint8_t> bytes;
  upe::WeightsFile file;
};

void load(const std::string& name, Loaded& out) {
  REQUIRE(upe::read_file_bytes((kDir + name).c_str(), out.bytes).is_ok());
  const upe::Status st = upe::WeightsFile::parse(out.bytes, out.file);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
}

std::vector<float> tensor(const upe::WeightsFile& f, const char* name) {
  const upe::TensorView* t = f.find_tensor(name);
  REQUIRE(t != nullptr);
  std::vector<float> v(static_cast<std::size_t>(t->element_count()));
  REQUIRE(upe::tensor_to_f32(*t, v).is_ok());
  return v;
}

// Runs the network of `weights` on the io file's inputs; returns max |error| against `expected_file`'s outputs.
double max_error(const char* weights, const char* inputs_file, const char* expected_file) {
  Loaded w, io, ref;
  load(weights, w);
  load(inputs_file, io);
  load(expected_file, ref);
  upe::Mlp mlp;
  const upe::Status st = upe::load_mlp(w.file, "mlp", mlp);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  const std::vector<float> x = tensor(io.file, "input");
  const std::vector<float> expected = tensor(ref.file, "expected");
  const int batch = static_cast<int>(x.size()) / mlp.input_size();
  REQUIRE(batch > 0);
  REQUIRE(expected.size() == static_cast<std::size_t>(batch * mlp.output_size()));
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(mlp, batch, ctx).is_ok());
  std::vector<float> y(expected.size());
  REQUIRE(mlp.run(ctx, x, y, batch).is_ok());
  double worst = 0;
  for (std::size_t i = 0; i < y.size(); ++i) worst = std::max(worst, std::abs(double(y[i]) - double(expected[i])));
  return worst;
}

}  // namespace

TEST_CASE("mlp file: each storage type reproduces numpy on its own stored weights within 1e-5") {
  for (const char* dtype : {"f32", "f16", "bf16"}) {
    const std::string w = std::string("mlp_") + dtype + ".upew";
    const std::string io = std::string("mlp_") + dtype + "_io.upew";
    const double err = max_error(w.c_str(), io.c_str(), io.c_str());
    CAPTURE(dtype);
    CAPTURE(err);
    CHECK(err < 1e-5);
  }
}

TEST_CASE("mlp file: 16-bit storage stays within its documented bound of the fp32 network") {
  // Bound for this fixture network (unit-scale inputs and weights): the
  // rounding of the weights alone, measured 7.8e-5 (f16) and 8.5e-4 (bf16);
  // the bounds leave ~6x headroom (bf16 keeps 8 mantissa bits, f16 11).
  const double f16 = max_error("mlp_f16.upew", "mlp_f32_io.upew", "mlp_f32_io.upew");
  const double bf16 = max_error("mlp_bf16.upew", "mlp_f32_io.upew", "mlp_f32_io.upew");
  MESSAGE("16-bit vs fp32 max abs error: f16 " << f16 << ", bf16 " << bf16);
  CHECK(f16 < 5e-4);
  CHECK(bf16 < 5e-3);
  CHECK(f16 > 0.0);  // the fixture really is 16-bit: a zero error would mean f32 was loaded
}

TEST_CASE("mlp file: the fixed-size loader checks the file's shapes") {
  Loaded w;
  load("mlp_f32.upew", w);
  upe::Mlp probe;
  REQUIRE(upe::load_mlp(w.file, "mlp", probe).is_ok());
  REQUIRE(probe.layer_count() == 3);
  CHECK(probe.input_size() == 12);
  upe::FixedMlp<12, 16, 16, 5> fixed;
  const upe::Status ok = upe::load_fixed_mlp(w.file, "mlp", fixed);
  CHECK_MESSAGE(ok.is_ok(), ok.message());
  upe::FixedMlp<12, 16, 16, 6> wrong;
  CHECK(upe::load_fixed_mlp(w.file, "mlp", wrong).code() == upe::ErrorCode::shape_mismatch);
  upe::Mlp missing;
  CHECK(upe::load_mlp(w.file, "no_such_net", missing).code() == upe::ErrorCode::missing_tensor);
}

TEST_CASE("mlp file: a layer-shape mismatch in the file is refused") {
  Loaded w;
  load("bad_layer_shape.upew", w);
  upe::Mlp mlp;
  CHECK(upe::load_mlp(w.file, "mlp", mlp).code() == upe::ErrorCode::shape_mismatch);
}

namespace {
std::vector<float> run_loaded(const char* weights, const upe::WeightLoadOptions& options,
                              upe::WeightStorage expect_storage) {
  Loaded w, io;
  load(weights, w);
  load("mlp_f32_io.upew", io);
  upe::Mlp mlp;
  const upe::Status st = upe::load_mlp(w.file, "mlp", mlp, options);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  CHECK(mlp.storage() == expect_storage);
  const std::vector<float> x = tensor(io.file, "input");
  const int batch = static_cast<int>(x.size()) / mlp.input_size();
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(mlp, batch, ctx).is_ok());
  std::vector<float> y(static_cast<std::size_t>(batch * mlp.output_size()));
  REQUIRE(mlp.run(ctx, x, y, batch).is_ok());
  return y;
}
}  // namespace

TEST_CASE("mlp file: weights re-encoded at load run the same numbers as the file written in that storage") {
  using S = upe::WeightStorage;
  const upe::WeightLoadOptions as_stored;
  for (S s : {S::f16, S::bf16}) {
    const char* native = s == S::f16 ? "mlp_f16.upew" : "mlp_bf16.upew";
    CAPTURE(upe::storage_name(s));
    // f32 file rounded here == the 16-bit file numpy rounded (round to nearest even in both).
    const std::vector<float> rounded_here = run_loaded("mlp_f32.upew", {true, s}, s);
    CHECK(rounded_here == run_loaded(native, as_stored, s));
    // 16-bit widened to f32 is exact: same products, same order, same outputs.
    CHECK(run_loaded(native, {true, S::f32}, S::f32) == run_loaded(native, as_stored, s));
  }
  // Asking for the storage the file already has changes nothing.
  CHECK(run_loaded("mlp_f32.upew", {true, S::f32}, S::f32) == run_loaded("mlp_f32.upew", as_stored, S::f32));
}
