// Proves the per-frame path never touches the heap: this binary replaces the
// global allocation functions with counting ones and runs FK and the MLP
// (dynamic and fixed-size) between two readings of the counter.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/weights/read_file.hpp"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return ::operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(n == 0 ? 1 : n);
}
void* operator new(std::size_t n, std::align_val_t a) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  const std::size_t al = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  const std::size_t al = static_cast<std::size_t>(a);
  return std::aligned_alloc(al, (n + al - 1) / al * al);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }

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
  for (int j = 0; j < 52; ++j) skel.add_joint("j" + std::to_string(j), j == 0 ? -1 : (j - 1) / 2, {0, 0.1f, 0});
  REQUIRE(upe::validate_skeleton(skel).is_ok());
  std::vector<glm::quat> local(52 * 4, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> roots(4), world(52 * 4);
  std::vector<glm::quat> world_q(52 * 4);
  std::vector<float> in(8 * 12, 0.3f), out(8 * 5);
  upe::FkJob fk;
  fk.skeleton = &skel;
  fk.batch = 4;
  fk.local_rotations = local;
  fk.root_translations = roots;
  fk.world_positions = world;
  fk.world_rotations = world_q;

  const long before = g_allocations.load();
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
  const long after = g_allocations.load();
  CHECK(ok);
  CHECK(after == before);
  // The counter itself works: loading does allocate.
  upe::Mlp again;
  REQUIRE(upe::load_mlp(file, "mlp", again).is_ok());
  CHECK(g_allocations.load() > after);
}
