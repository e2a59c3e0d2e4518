// Proves the FK and MLP per-frame paths never touch the heap: the counting
// allocator (allocation_counter.cpp) is read before and after running FK and
// the MLP (dynamic and fixed-size), including calls that fail.
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "upe/fk.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/retarget/anchor.hpp"
#include "upe/weights/read_file.hpp"

TEST_CASE("no allocation: FK, MLP and fixed MLP run() never touch the heap") {
  std::vector<std::uint8_t> bytes;
  upe::WeightsFile file;
  REQUIRE(upe::read_file_bytes((std::string(UPE_TEST_DATA_DIR) + "/weights/mlp_f16.upew").c_str(), bytes).is_ok());
  REQUIRE(upe::WeightsFile::parse(bytes, file).is_ok());
  upe::Mlp mlp;
  REQUIRE(upe::load_mlp(file, "mlp", mlp).is_ok());
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(mlp, 8, ctx).is_ok());
  upe::FixedMlp<12, 16, 16, 5> fixed;
  REQUIRE(upe::load_fixed_mlp(file, "mlp", fixed).is_ok());
  static upe::FixedMlp<12, 16, 16, 5>::Context<8> fixed_ctx;

  upe::Skeleton skel;
  constexpr int kJ = upe::kAnchorJointCount;  // an anchor-sized skeleton
  for (int j = 0; j < kJ; ++j) skel.add_joint("j" + std::to_string(j), j == 0 ? -1 : (j - 1) / 2, {0, 0.1f, 0});
  REQUIRE(upe::validate_skeleton(skel).is_ok());
  std::vector<glm::quat> local(kJ * 4, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> roots(4), world(kJ * 4);
  std::vector<glm::quat> world_q(kJ * 4);
  std::vector<float> in(8 * 12, 0.3f), out(8 * 5);
  upe::FkJob fk;
  fk.skeleton = &skel;
  fk.batch = 4;
  fk.local_rotations = local;
  fk.root_translations = roots;
  fk.world_positions = world;
  fk.world_rotations = world_q;

  const long before = upe_test::allocation_count();
  bool ok = true;
  for (int i = 0; i < 10; ++i) {
    ok = ok && fk.run().is_ok();
    ok = ok && mlp.run(ctx, upe::Span<const float>(in.data(), 12), upe::Span<float>(out.data(), 5), 1).is_ok();
    ok = ok && mlp.run(ctx, in, out, 8).is_ok();
    ok = ok && fixed.run(fixed_ctx, in, out, 8).is_ok();
    // Errors are built without allocating too.
    ok = ok && mlp.run(ctx, in, out, 9).code() == upe::ErrorCode::size_mismatch;
    float r6[6];
    upe::quat_to_6d(local[3], r6);
    ok = ok && upe::is_finite(upe::quat_from_6d(r6));
  }
  const long after = upe_test::allocation_count();
  CHECK(ok);
  CHECK(after == before);
  // The counter itself works: loading does allocate.
  upe::Mlp again;
  REQUIRE(upe::load_mlp(file, "mlp", again).is_ok());
  CHECK(upe_test::allocation_count() > after);
}
