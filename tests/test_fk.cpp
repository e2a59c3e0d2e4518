// FK against analytic cases.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "upe/fk.hpp"

namespace {

upe::Skeleton make_chain() {
  upe::Skeleton s;
  s.add_joint("root", -1, {0, 1, 0});
  s.add_joint("a", 0, {0, 0, 1});
  s.add_joint("b", 1, {0, 0, 2});
  s.add_joint("side", 0, {1, 0, 0});
  return s;
}

void check_vec(const glm::vec3& a, const glm::vec3& b, float tol = 1e-5f) {
  CHECK(std::abs(a.x - b.x) <= tol);
  CHECK(std::abs(a.y - b.y) <= tol);
  CHECK(std::abs(a.z - b.z) <= tol);
}

}  // namespace

TEST_CASE("fk: rest pose of a chain sums offsets") {
  const upe::Skeleton s = make_chain();
  REQUIRE(upe::validate_skeleton(s).is_ok());
  std::vector<glm::quat> local(4, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> pos(4);
  upe::FkJob job;
  job.skeleton = &s;
  job.local_rotations = local;
  job.world_positions = pos;
  REQUIRE(job.run().is_ok());
  check_vec(pos[0], {0, 1, 0});
  check_vec(pos[1], {0, 1, 1});
  check_vec(pos[2], {0, 1, 3});
  check_vec(pos[3], {1, 1, 0});
}

TEST_CASE("fk: 90 degree turns compose down the chain") {
  const upe::Skeleton s = make_chain();
  const float half_pi = 1.57079632679f;
  std::vector<glm::quat> local(4, glm::quat(1, 0, 0, 0));
  local[0] = upe::quat_from_axis_angle({0, 1, 0}, half_pi);  // +Z -> +X
  local[1] = upe::quat_from_axis_angle({1, 0, 0}, half_pi);  // then bone b turns towards -Y
  std::vector<glm::vec3> pos(4);
  std::vector<glm::quat> rot(4);
  const glm::vec3 root_t{5, 0, 0};
  upe::FkJob job;
  job.skeleton = &s;
  job.local_rotations = local;
  job.root_translations = upe::Span<const glm::vec3>(&root_t, 1);
  job.world_positions = pos;
  job.world_rotations = rot;
  REQUIRE(job.run().is_ok());
  check_vec(pos[0], {5, 0, 0});
  check_vec(pos[1], {6, 0, 0});
  // joint 1 world = Ry(90) * Rx(90): local +Z -> (Rx) -Y -> (Ry) -Y.
  check_vec(pos[2], {6, -2, 0});
  check_vec(pos[3], {5, 0, -1});
  const glm::vec3 z_axis_of_b = rot[2] * glm::vec3(0, 0, 1);
  check_vec(z_axis_of_b, {0, -1, 0});
}

TEST_CASE("fk: batch equals one pose at a time") {
  const upe::Skeleton s = make_chain();
  std::vector<glm::quat> local;
  std::vector<glm::vec3> roots;
  for (int b = 0; b < 3; ++b) {
    for (int j = 0; j < 4; ++j)
      local.push_back(upe::quat_from_axis_angle(glm::normalize(glm::vec3(1, b, j + 1)), 0.3f * float(b + j)));
    roots.push_back({float(b), 0, 0});
  }
  std::vector<glm::vec3> batch_pos(12);
  upe::FkJob job;
  job.skeleton = &s;
  job.batch = 3;
  job.local_rotations = local;
  job.root_translations = roots;
  job.world_positions = batch_pos;
  REQUIRE(job.run().is_ok());
  for (int b = 0; b < 3; ++b) {
    std::vector<glm::vec3> one(4);
    upe::FkJob single;
    single.skeleton = &s;
    single.local_rotations = upe::Span<const glm::quat>(local.data() + 4 * b, 4);
    single.root_translations = upe::Span<const glm::vec3>(roots.data() + b, 1);
    single.world_positions = one;
    REQUIRE(single.run().is_ok());
    for (int j = 0; j < 4; ++j) check_vec(one[j], batch_pos[4 * b + j], 0);
  }
}

TEST_CASE("fk: bad inputs are errors, not crashes") {
  const upe::Skeleton s = make_chain();
  std::vector<glm::quat> local(4, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> pos(4);
  upe::FkJob job;
  job.skeleton = &s;
  job.local_rotations = local;
  job.world_positions = pos;

  SUBCASE("wrong joint count") {
    std::vector<glm::quat> three(3, glm::quat(1, 0, 0, 0));
    job.local_rotations = three;
    CHECK(job.run().code() == upe::ErrorCode::size_mismatch);
  }
  SUBCASE("NaN rotation") {
    local[2].x = std::nanf("");
    CHECK(job.run().code() == upe::ErrorCode::non_finite);
  }
  SUBCASE("zero quaternion") {
    local[1] = glm::quat(0, 0, 0, 0);
    CHECK(job.run().code() == upe::ErrorCode::non_finite);
  }
  SUBCASE("null skeleton") {
    job.skeleton = nullptr;
    CHECK(job.run().code() == upe::ErrorCode::invalid_argument);
  }
}

TEST_CASE("skeleton validation names the problem") {
  upe::Skeleton s = make_chain();
  REQUIRE(upe::validate_skeleton(s).is_ok());
  SUBCASE("child before parent") {
    s.parents[1] = 2;
    const upe::Status st = upe::validate_skeleton(s);
    CHECK(st.code() == upe::ErrorCode::bad_skeleton);
    CHECK(std::string(st.message()).find("depth-first") != std::string::npos);
  }
  SUBCASE("self cycle") {
    s.parents[2] = 2;
    CHECK(upe::validate_skeleton(s).code() == upe::ErrorCode::bad_skeleton);
  }
  SUBCASE("duplicate name") {
    s.names[3] = "a";
    CHECK(std::string(upe::validate_skeleton(s).message()).find("'a' is used twice") != std::string::npos);
  }
  SUBCASE("empty name") {
    s.names[2].clear();
    CHECK(upe::validate_skeleton(s).code() == upe::ErrorCode::bad_skeleton);
  }
  SUBCASE("non-finite rest") {
    s.rest_translations[1].y = INFINITY;
    CHECK(upe::validate_skeleton(s).code() == upe::ErrorCode::non_finite);
  }
  SUBCASE("too many joints") {
    upe::Skeleton big;
    for (int i = 0; i <= upe::Skeleton::kMaxJoints; ++i) big.add_joint("j" + std::to_string(i), i - 1, {0, 0, 0});
    CHECK(upe::validate_skeleton(big).code() == upe::ErrorCode::too_many_joints);
  }
  SUBCASE("empty skeleton") { CHECK(upe::validate_skeleton(upe::Skeleton{}).code() == upe::ErrorCode::bad_skeleton); }
}
