// Hostile inputs at the core entry points: each gets its specific error or a
// documented finite result, never undefined behaviour (CI runs this under
// ASan+UBSan). The weights-file corruptions are in test_weights_format.cpp,
// the readers' malformed files in test_bvh.cpp / test_asf_amc.cpp, the IK and
// retargeting ones in test_ik.cpp / test_retarget.cpp.
#include <doctest/doctest.h>

#include <cfloat>
#include <cmath>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/weights/read_file.hpp"

namespace {

upe::Skeleton chain(int n, float bone = 0.1f) {
  upe::Skeleton s;
  for (int j = 0; j < n; ++j) s.add_joint("j" + std::to_string(j), j - 1, {0, j == 0 ? 1.0f : bone, 0});
  return s;
}

upe::Status run_fk(const upe::Skeleton& s, std::vector<glm::quat>& q, std::vector<glm::vec3>& out,
                   const glm::vec3* root = nullptr) {
  upe::FkJob fk;
  fk.skeleton = &s;
  fk.local_rotations = q;
  if (root != nullptr) fk.root_translations = upe::Span<const glm::vec3>(root, 1);
  fk.world_positions = out;
  return fk.run();
}

struct LoadedMlp {
  std::vector<std::uint8_t> bytes;
  upe::WeightsFile file;
  upe::Mlp mlp;
  upe::MlpContext ctx;
};

void load_fixture_mlp(LoadedMlp& m) {
  REQUIRE(upe::read_file_bytes((std::string(UPE_TEST_DATA_DIR) + "/weights/mlp_f32.upew").c_str(), m.bytes).is_ok());
  REQUIRE(upe::WeightsFile::parse(m.bytes, m.file).is_ok());
  REQUIRE(upe::load_mlp(m.file, "mlp", m.mlp).is_ok());
  REQUIRE(upe::MlpContext::create(m.mlp, 4, m.ctx).is_ok());
}

}  // namespace

TEST_CASE("hostile: skeletons of 0, 1 and the maximum joint count") {
  CHECK(upe::validate_skeleton(upe::Skeleton{}).code() == upe::ErrorCode::bad_skeleton);
  const upe::Skeleton one = chain(1);
  REQUIRE(upe::validate_skeleton(one).is_ok());
  std::vector<glm::quat> q1(1, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> p1(1);
  REQUIRE(run_fk(one, q1, p1).is_ok());
  CHECK(p1[0].y == 1.0f);

  const upe::Skeleton max = chain(upe::Skeleton::kMaxJoints, 0.001f);
  REQUIRE(upe::validate_skeleton(max).is_ok());
  std::vector<glm::quat> qm(max.parents.size(), upe::quat_from_axis_angle({1, 0, 0}, 0.01f));
  std::vector<glm::vec3> pm(max.parents.size());
  REQUIRE(run_fk(max, qm, pm).is_ok());  // world rotations kept in the job's fixed stack buffer
  CHECK(upe::is_finite(pm.back()));
  CHECK(upe::validate_skeleton(chain(upe::Skeleton::kMaxJoints + 1)).code() == upe::ErrorCode::too_many_joints);
}

TEST_CASE("hostile: FK rejects NaN, Inf and mismatched poses; zero-length bones are fine") {
  const upe::Skeleton s = chain(4);
  std::vector<glm::quat> q(4, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> p(4);
  q[2] = glm::quat(INFINITY, 0, 0, 0);
  CHECK(run_fk(s, q, p).code() == upe::ErrorCode::non_finite);
  q[2] = glm::quat(1, 0, 0, 0);
  const glm::vec3 nan_root(NAN, 0, 0);
  CHECK(run_fk(s, q, p, &nan_root).code() == upe::ErrorCode::non_finite);
  // Unnormalised quaternions are normalised (documented), huge ones included.
  q[1] = glm::quat(1e30f, 0, 0, 0);
  REQUIRE(run_fk(s, q, p).is_ok());
  CHECK(std::abs(p[3].y - 1.3f) < 1e-5f);
  // A pose for another skeleton.
  std::vector<glm::quat> wrong(5, glm::quat(1, 0, 0, 0));
  CHECK(run_fk(s, wrong, p).code() == upe::ErrorCode::size_mismatch);
  // Zero-length bones: the child sits on its parent, nothing divides by the length.
  const upe::Skeleton flat = chain(4, 0.0f);
  REQUIRE(upe::validate_skeleton(flat).is_ok());
  q.assign(4, upe::quat_from_axis_angle({0, 0, 1}, 1.0f));
  REQUIRE(run_fk(flat, q, p).is_ok());
  CHECK(p[3] == p[0]);
  // Huge but finite root: finite result.
  const glm::vec3 far_root(1e30f, 0, 0);
  REQUIRE(run_fk(s, q, p, &far_root).is_ok());
  CHECK(upe::is_finite(p[3]));
}

TEST_CASE("hostile: MLP rejects non-finite input and reports overflow instead of returning Inf") {
  LoadedMlp m;
  load_fixture_mlp(m);
  std::vector<float> in(12, 0.5f), out(5);
  REQUIRE(m.mlp.run(m.ctx, in, out).is_ok());
  in[7] = -INFINITY;
  CHECK(m.mlp.run(m.ctx, in, out).code() == upe::ErrorCode::non_finite);
  in.assign(12, FLT_MAX);
  const upe::Status overflow = m.mlp.run(m.ctx, in, out);
  CHECK(overflow.code() == upe::ErrorCode::non_finite);
  CHECK(std::string(overflow.message()).find("overflow") != std::string::npos);
  // Mismatched sizes (a pose for another skeleton's network).
  std::vector<float> in13(13, 0.0f);
  CHECK(m.mlp.run(m.ctx, in13, out).code() == upe::ErrorCode::size_mismatch);
  CHECK(m.mlp.run(m.ctx, in, out, 0).code() == upe::ErrorCode::invalid_argument);
  CHECK(m.mlp.run(m.ctx, in, out, -3).code() == upe::ErrorCode::invalid_argument);
}

TEST_CASE("determinism: the same inputs give bit-identical outputs from fresh models and contexts") {
  std::vector<float> first, second;
  for (std::vector<float>* out : {&first, &second}) {
    LoadedMlp m;
    load_fixture_mlp(m);
    std::vector<float> in(4 * 12), y(4 * 5);
    for (std::size_t i = 0; i < in.size(); ++i) in[i] = std::sin(0.37f * float(i));
    REQUIRE(m.mlp.run(m.ctx, in, y, 4).is_ok());
    const upe::Skeleton s = chain(30);
    std::vector<glm::quat> q(30);
    for (std::size_t j = 0; j < q.size(); ++j) q[j] = upe::quat_from_axis_angle({0.6f, 0.8f, 0}, y[j % y.size()]);
    std::vector<glm::vec3> p(30);
    REQUIRE(run_fk(s, q, p).is_ok());
    out->assign(y.begin(), y.end());
    for (const glm::vec3& v : p) out->insert(out->end(), {v.x, v.y, v.z});
  }
  REQUIRE(first.size() == second.size());
  CHECK(std::memcmp(first.data(), second.data(), first.size() * sizeof(float)) == 0);
}
