// Regression tests for the runtime bugs of issue 18 ("Bugs"), one TEST_CASE
// per bug (select them with -tc='bug*'). Each failed (or crashed, or hung)
// before its fix.
#include <doctest/doctest.h>

#include <pthread.h>

#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "upe/aligned_buffer.hpp"
#include "upe/fk.hpp"
#include "upe/ik/ik_refiner.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/model.hpp"
#include "upe/retarget/retarget.hpp"
#include "upe/skeleton.hpp"
#include "upe/status.hpp"
#include "upe/weights/read_file.hpp"

namespace {

// Three roots (as glTF skins have): two chains and a lone joint.
upe::Skeleton three_roots() {
  upe::Skeleton s;
  s.add_joint("a0", -1, {0, 0, 0});
  s.add_joint("a1", 0, {0, 0.3f, 0});
  s.add_joint("a2", 1, {0, 0.3f, 0});
  s.add_joint("b0", -1, {1, 0, 0});
  s.add_joint("b1", 3, {0.3f, 0, 0});
  s.add_joint("b2", 4, {0.3f, 0, 0});
  s.add_joint("c0", -1, {0, 0, 1});
  return s;
}

glm::quat axis_angle(float x, float y, float z, float angle) {
  return upe::quat_from_axis_angle(glm::normalize(glm::vec3(x, y, z)), angle);
}

}  // namespace

TEST_CASE("bug 1: IkRefiner with several roots: no out-of-bounds write, every root's chain solved") {
  const upe::Skeleton s = three_roots();
  REQUIRE(upe::validate_skeleton(s).is_ok());  // several roots are valid skeletons
  upe::IkSettings settings;
  settings.max_iterations = 60;
  settings.min_relative_decrease = 0.0f;
  upe::IkRefiner refiner;
  upe::Status st = upe::IkRefiner::create(s, settings, {}, {}, refiner);  // ASan: OOB write before the fix
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  upe::IkContext ctx;
  REQUIRE(upe::IkContext::create(refiner, ctx).is_ok());
  // Targets: FK of a pose that turns both chains, the second root included.
  std::vector<glm::quat> pose(s.rest_rotations);
  pose[0] = axis_angle(0, 0, 1, 0.4f);
  pose[1] = axis_angle(1, 0, 0, 0.5f);
  pose[3] = axis_angle(0, 0, 1, 0.6f);  // the second root's rotation moves b1 and b2
  pose[4] = axis_angle(0, 1, 0, 0.3f);
  const std::size_t n = s.parents.size();
  std::vector<glm::vec3> targets(n);
  upe::FkJob fk{&s, 1, pose, {}, {}, targets, {}};
  REQUIRE(fk.run().is_ok());
  std::vector<glm::quat> solution(s.rest_rotations);
  glm::vec3 root = s.rest_translations[0];
  upe::IkResult result;
  st = refiner.run(ctx, targets, solution, root, &result);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  CHECK(result.max_error < 1e-3f);
  std::vector<glm::vec3> got(n);
  upe::FkJob fk2{&s, 1, solution, {}, {}, got, {}};
  REQUIRE(fk2.run().is_ok());
  for (std::size_t j = 0; j < n; ++j) CHECK(glm::length(got[j] - targets[j]) < 1e-3f);
  // The extra roots stay where their rest translation puts them.
  CHECK(got[3] == s.rest_translations[3]);
  CHECK(got[6] == s.rest_translations[6]);
  // The gradient path is fine with several roots too.
  std::vector<glm::vec3> grad(n);
  CHECK(refiner.gradient(ctx, targets, solution, root, grad).is_ok());
}

TEST_CASE("bug 2: map_joints_by_name validates its skeleton: cycles and bad parents are errors, not hangs") {
  // Head -> Neck -> Spine -> Neck: a parent cycle (the spine walk looped forever before the fix).
  upe::Skeleton cycle;
  cycle.add_joint("Hips", -1, {0, 1, 0});
  cycle.add_joint("Spine", 2, {0, 0.1f, 0});
  cycle.add_joint("Neck", 1, {0, 0.1f, 0});
  cycle.add_joint("Head", 2, {0, 0.1f, 0});
  upe::JointMap m;
  upe::Status st = upe::map_joints_by_name(cycle, {}, m);
  CHECK(st.code() == upe::ErrorCode::bad_skeleton);
  const std::string msg = st.message();
  CHECK(msg.find("map_joints_by_name") != std::string::npos);
  CHECK(msg.find("('Spine') has parent 2") != std::string::npos);
  // A parent out of range (read out of bounds before the fix).
  upe::Skeleton out_of_range = cycle;
  out_of_range.parents = {-1, 0, 1, 17};
  CHECK(upe::map_joints_by_name(out_of_range, {}, m).code() == upe::ErrorCode::bad_skeleton);
  // Arrays that disagree, an empty skeleton.
  upe::Skeleton short_names = cycle;
  short_names.names.pop_back();
  CHECK(upe::map_joints_by_name(short_names, {}, m).code() == upe::ErrorCode::bad_skeleton);
  CHECK(upe::map_joints_by_name(upe::Skeleton{}, {}, m).code() == upe::ErrorCode::bad_skeleton);
  // A valid skeleton with several roots still maps (errors only for what is missing).
  upe::Skeleton roots = cycle;
  roots.parents = {-1, 0, 1, 2};
  roots.add_joint("Prop", -1, {1, 0, 0});
  st = upe::map_joints_by_name(roots, {}, m);
  CHECK(st.code() == upe::ErrorCode::unknown_joint);
  CHECK(std::string(st.message()).find("required joints unmapped") != std::string::npos);
}

namespace {
std::string weights_path(const char* name) { return std::string(UPE_TEST_DATA_DIR) + "/weights/" + name; }
}  // namespace

TEST_CASE("bug 3: load_mlp from a weights file at an odd address (UBSan clean, same network)") {
  for (const char* name : {"mlp_f32.upew", "mlp_f16.upew", "mlp_bf16.upew"}) {
    CAPTURE(name);
    std::vector<std::uint8_t> bytes;
    REQUIRE(upe::read_file_bytes(weights_path(name).c_str(), bytes).is_ok());
    // The same bytes at an address that is 1 mod 64 (misaligned for every element type).
    std::vector<std::uint8_t> storage(bytes.size() + 128);
    std::size_t shift = 0;
    while ((reinterpret_cast<std::uintptr_t>(storage.data() + shift) & 63u) != 1u) ++shift;
    std::uint8_t* odd = storage.data() + shift;
    std::memcpy(odd, bytes.data(), bytes.size());
    upe::WeightsFile aligned_file, odd_file;
    REQUIRE(upe::WeightsFile::parse(bytes, aligned_file).is_ok());
    upe::Status st = upe::WeightsFile::parse(upe::Span<const std::uint8_t>(odd, bytes.size()), odd_file);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    // As stored, and re-encoded to every storage at load.
    std::vector<upe::WeightLoadOptions> loads(1);
    for (const upe::WeightStorage as :
         {upe::WeightStorage::f32, upe::WeightStorage::f16, upe::WeightStorage::bf16, upe::WeightStorage::bf16_dot}) {
      upe::WeightLoadOptions opt;
      opt.convert = true;
      opt.storage = as;
      loads.push_back(opt);
    }
    for (const upe::WeightLoadOptions& opt : loads) {
      CAPTURE(upe::storage_name(opt.storage));
      CAPTURE(opt.convert);
      upe::Mlp a, b;
      REQUIRE(upe::load_mlp(aligned_file, "mlp", a, opt).is_ok());
      st = upe::load_mlp(odd_file, "mlp", b, opt);  // UBSan: misaligned load before the fix
      REQUIRE_MESSAGE(st.is_ok(), st.message());
      upe::MlpContext ca, cb;
      REQUIRE(upe::MlpContext::create(a, 1, ca).is_ok());
      REQUIRE(upe::MlpContext::create(b, 1, cb).is_ok());
      std::vector<float> in(static_cast<std::size_t>(a.input_size()));
      for (std::size_t i = 0; i < in.size(); ++i) in[i] = 0.1f * static_cast<float>(i % 7) - 0.3f;
      std::vector<float> oa(static_cast<std::size_t>(a.output_size())), ob(oa.size());
      REQUIRE(a.run(ca, in, oa).is_ok());
      REQUIRE(b.run(cb, in, ob).is_ok());
      CHECK(std::memcmp(oa.data(), ob.data(), sizeof(float) * oa.size()) == 0);
    }
  }
}

namespace {
std::string shipped(const char* file) { return std::string(UPE_TEST_DATA_DIR) + "/../../models/" + file; }
}  // namespace

TEST_CASE("bug 4: ik_result and predicted_target_joints out of range") {
  upe::CoreModel core;
  upe::TopologyModel src, tgt;
  REQUIRE(upe::CoreModel::load_file(shipped("core_bf16.upew").c_str(), core).is_ok());
  REQUIRE(upe::TopologyModel::load_file(shipped("cmu_mb_bf16.upew").c_str(), core, src).is_ok());
  REQUIRE(upe::TopologyModel::load_file(shipped("m21_bf16.upew").c_str(), core, tgt).is_ok());
  upe::RetargetOptions options;
  options.refine = true;
  upe::RetargetContext ctx;
  REQUIRE(upe::RetargetContext::create(core, &src, &tgt, 2, options, ctx).is_ok());
  const upe::Skeleton& ss = src.skeleton();
  const std::size_t jt = static_cast<std::size_t>(tgt.joint_count());
  std::vector<glm::quat> rot(ss.rest_rotations);
  for (std::size_t j = 1; j < rot.size(); j += 3) rot[j] = axis_angle(1, 0.2f, 0, 0.3f) * rot[j];
  const glm::vec3 root = ss.rest_translations[0];
  std::vector<glm::quat> out_rot(jt);
  glm::vec3 out_root(0.0f);
  REQUIRE(
      ctx.retarget(rot, upe::Span<const glm::vec3>(&root, 1), out_rot, upe::Span<glm::vec3>(&out_root, 1), 1).is_ok());
  REQUIRE(ctx.ik_result(0).iterations > 0);
  // Out of range: an empty result, never character 0's (returned slot 0 before the fix).
  for (const int bad : {-1, 2, 64, 1000, INT_MIN, INT_MAX}) {
    CAPTURE(bad);
    const upe::IkResult& r = ctx.ik_result(bad);
    CHECK(r.iterations == 0);
    CHECK(!r.converged);
    CHECK(r.max_error == 0.0f);
    upe::IkResult checked;
    CHECK(ctx.ik_result(bad, checked).code() == upe::ErrorCode::invalid_argument);
    CHECK(ctx.predicted_target_joints(bad).empty());  // pointed past the buffer before the fix
  }
  upe::IkResult r0;
  REQUIRE(ctx.ik_result(0, r0).is_ok());
  CHECK(r0.iterations == ctx.ik_result(0).iterations);
  CHECK(ctx.ik_result(1, r0).is_ok());  // in range (max_batch 2), not run this frame
  CHECK(ctx.predicted_target_joints(0).size() == 3 * jt);
  CHECK(ctx.predicted_target_joints(1).size() == 3 * jt);
  // An encode-only context has no target joints at all.
  upe::RetargetContext enc;
  REQUIRE(upe::RetargetContext::create(core, &src, nullptr, 1, options, enc).is_ok());
  CHECK(enc.predicted_target_joints(0).empty());
  CHECK(enc.ik_result(0).iterations == 0);
}

namespace {
bool is_oom(const upe::Status& st) { return st.code() == upe::ErrorCode::out_of_memory; }
}  // namespace

TEST_CASE("bug 5: running out of memory is out_of_memory, never invalid_argument or an exception") {
  // Sizes that cannot be allocated: refused before any allocation (the rounding overflowed before the fix).
  upe::AlignedBuffer<unsigned char> bytes;
  CHECK(!bytes.allocate(SIZE_MAX - 10));
  CHECK(bytes.data() == nullptr);
  CHECK(bytes.size() == 0);
  CHECK(!bytes.allocate(SIZE_MAX / 2 + 1));
  upe::AlignedBuffer<float> floats;
  CHECK(!floats.allocate(SIZE_MAX / 4));
  CHECK(!floats.allocate(SIZE_MAX / 8));
  CHECK(floats.allocate(16));
  CHECK(floats.size() == 16);
  upe::MlpContext ctx;
  upe::Status st = upe::MlpContext::create_for_width(INT_MAX, INT_MAX, ctx);
  CHECK_MESSAGE(is_oom(st), st.message());
  CHECK(std::string(st.message()).find("out of memory") != std::string::npos);

  // Every allocation of a load path failing in turn (failure injection in the
  // test binary's operator new): out_of_memory each time, no exception escapes.
  std::vector<std::uint8_t> file_bytes;
  REQUIRE(upe::read_file_bytes(weights_path("mlp_f16.upew").c_str(), file_bytes).is_ok());
  upe::WeightsFile file;
  REQUIRE(upe::WeightsFile::parse(file_bytes, file).is_ok());
  upe::WeightLoadOptions convert;
  convert.convert = true;
  convert.storage = upe::WeightStorage::f32;
  const upe::Skeleton skel = three_roots();
  upe::Skeleton named;
  for (const char* j : {"Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "Spine", "Neck", "Head"})
    named.add_joint(j, named.joint_count() - 1, {0, 0.1f, 0});
  enum Path { kLoadMlp, kRefiner, kContext, kMap, kPaths };
  for (int path = 0; path < kPaths; ++path) {
    CAPTURE(path);
    int failures = 0, other = 0;
    bool done = false;
    upe::IkRefiner refiner;
    if (path == kContext) REQUIRE(upe::IkRefiner::create(skel, {}, {}, {}, refiner).is_ok());
    for (long k = 0; k < 200 && !done; ++k) {
      upe::Status r;
      bool threw = false;
      upe::Mlp mlp;
      upe::IkRefiner ref2;
      upe::IkContext ikc;
      upe::JointMap map;
      upe_test::fail_allocations_after(k);
      try {
        if (path == kLoadMlp) r = upe::load_mlp(file, "mlp", mlp, convert);
        if (path == kRefiner) r = upe::IkRefiner::create(skel, {}, {}, {}, ref2);
        if (path == kContext) r = upe::IkContext::create(refiner, ikc);
        if (path == kMap) r = upe::map_joints_by_name(named, {}, map);
      } catch (...) {
        threw = true;
      }
      upe_test::fail_allocations_after(-1);
      REQUIRE_FALSE(threw);
      if (r.code() == upe::ErrorCode::out_of_memory)
        ++failures;
      else if (path == kMap ? r.code() == upe::ErrorCode::unknown_joint : r.is_ok())
        done = true;  // every allocation succeeded: the call's ordinary result
      else
        ++other;
    }
    CHECK(done);
    CHECK(failures > 0);
    CHECK(other == 0);
  }
}

namespace {

struct FkOnStack {
  const upe::Skeleton* skeleton = nullptr;
  const std::vector<glm::quat>* rotations = nullptr;
  std::vector<glm::vec3>* positions = nullptr;
  upe::ErrorCode code = upe::ErrorCode::invalid_argument;
  const unsigned char* entry = nullptr;  // the thread function's frame
};

void* fk_thread(void* arg) {
  FkOnStack* job = static_cast<FkOnStack*>(arg);
  job->entry = static_cast<const unsigned char*>(__builtin_frame_address(0));
  upe::FkJob fk;
  fk.skeleton = job->skeleton;
  fk.local_rotations = *job->rotations;
  fk.world_positions = *job->positions;
  job->code = fk.run().code();
  return nullptr;
}

// The deepest byte of a painted stack that was written (the stack grows down).
__attribute__((no_sanitize_address)) std::size_t lowest_touched(const unsigned char* stack, std::size_t size) {
  std::size_t i = 0;
  while (i < size && stack[i] == 0xA5) ++i;
  return i;
}

// Stack bytes one FK run uses on a thread of its own (from the thread function's frame down).
std::size_t fk_stack_use(const upe::Skeleton& s, const std::vector<glm::quat>& q, std::vector<glm::vec3>& p) {
  const std::size_t size = 512 * 1024;
  unsigned char* stack = static_cast<unsigned char*>(std::aligned_alloc(4096, size));
  REQUIRE(stack != nullptr);
  std::memset(stack, 0xA5, size);
  FkOnStack job;
  job.skeleton = &s;
  job.rotations = &q;
  job.positions = &p;
  pthread_attr_t attr;
  REQUIRE(pthread_attr_init(&attr) == 0);
  REQUIRE(pthread_attr_setstack(&attr, stack, size) == 0);
  pthread_t thread;
  REQUIRE(pthread_create(&thread, &attr, fk_thread, &job) == 0);
  REQUIRE(pthread_join(thread, nullptr) == 0);
  pthread_attr_destroy(&attr);
  const std::size_t low = lowest_touched(stack, size);
  const std::size_t entry = static_cast<std::size_t>(job.entry - stack);
  std::free(stack);
  CHECK(job.code == upe::ErrorCode::ok);
  REQUIRE(entry > low);
  return entry - low;
}

}  // namespace

TEST_CASE("bug 6: FK of the largest skeleton fits a fibre's stack, same results as with world rotations kept") {
  const int n = upe::Skeleton::kMaxJoints;
  // A chain (deeper than the kept chain window), a heap-ordered binary tree
  // (breadth-first: parents not on the current chain) and a humanoid-like
  // depth-first tree with several roots.
  for (int shape = 0; shape < 3; ++shape) {
    CAPTURE(shape);
    upe::Skeleton s;
    for (int j = 0; j < n; ++j) {
      const int parent = j == 0       ? -1
                         : shape == 0 ? j - 1
                         : shape == 1 ? (j - 1) / 2
                                      : (j % 97 == 0 ? -1 : j - 1 - (j % 3 == 0));
      s.add_joint("j" + std::to_string(j), parent,
                  {0.01f * static_cast<float>(j % 5), 0.02f, 0.001f * static_cast<float>(j % 3)});
    }
    REQUIRE(upe::validate_skeleton(s).is_ok());
    std::vector<glm::quat> q(static_cast<std::size_t>(n));
    for (int j = 0; j < n; ++j)
      q[static_cast<std::size_t>(j)] =
          axis_angle(1.0f, 0.3f * static_cast<float>(j % 4), 0.5f, 0.05f * static_cast<float>(j % 11));
    std::vector<glm::vec3> p(static_cast<std::size_t>(n)), p_kept(p.size());
    std::vector<glm::quat> w_kept(p.size());
    const std::size_t used = fk_stack_use(s, q, p);
    MESSAGE("FK stack use (shape " << shape << "): " << used << " bytes");
    CHECK(used < 8 * 1024);  // 16 KiB of rotations alone before the fix
    upe::FkJob kept{&s, 1, q, {}, {}, p_kept, w_kept};
    REQUIRE(kept.run().is_ok());
    CHECK(std::memcmp(p.data(), p_kept.data(), sizeof(glm::vec3) * p.size()) == 0);
  }
}

TEST_CASE("bug 7: Status: success leaves the message buffer alone, errors keep their messages") {
  // ok() writes the code only (zero-filled 256 bytes before the fix).
  alignas(upe::Status) unsigned char raw[sizeof(upe::Status)];
  volatile unsigned char* v = raw;
  for (std::size_t i = 0; i < sizeof(raw); ++i) v[i] = 0xA5;
  upe::Status* s = new (raw) upe::Status(upe::Status::ok());
  std::size_t changed = 0;
  for (std::size_t i = 0; i < sizeof(raw); ++i) changed += v[i] != 0xA5;
  CHECK(changed <= sizeof(upe::ErrorCode));
  CHECK(s->is_ok());
  CHECK(std::string(s->message()) == "ok");
  s->~Status();
  // Messages: formatted, copied, propagated, cut at the capacity.
  const upe::Status e = upe::Status::error(upe::ErrorCode::bad_skeleton, "joint %d ('%s') is %s", 3, "Hips", "bad");
  CHECK(!e);
  CHECK(std::string(e.message()) == "joint 3 ('Hips') is bad");
  upe::Status copy = e;
  CHECK(copy.code() == upe::ErrorCode::bad_skeleton);
  CHECK(std::string(copy.message()) == "joint 3 ('Hips') is bad");
  copy = upe::Status::ok();
  CHECK(std::string(copy.message()) == "ok");
  auto fails = []() -> upe::Status {
    UPE_TRY(upe::Status::ok());
    UPE_TRY(upe::Status::error(upe::ErrorCode::truncated, "%s", ""));
    return upe::Status::error(upe::ErrorCode::io_error, "not reached");
  };
  const upe::Status f = fails();
  CHECK(f.code() == upe::ErrorCode::truncated);
  CHECK(std::string(f.message()).empty());
  const std::string longer(1000, 'x');
  const upe::Status cut = upe::Status::error(upe::ErrorCode::parse_error, "%s", longer.c_str());
  CHECK(std::string(cut.message()) == std::string(upe::Status::kMessageCapacity - 1, 'x'));
  CHECK(std::string(upe::error_code_name(upe::ErrorCode::out_of_memory)) == "out_of_memory");
}
