// Two-bone leg IK (ik/leg_ik.hpp) on a hand-built leg: the ankle must land on
// reachable targets exactly, on the reach limit along the target direction
// otherwise, the toe must point at its target, and bone lengths never change
// (it only rotates). Independent check: FK of the returned rotations.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "upe/fk.hpp"
#include "upe/ik/leg_ik.hpp"
#include "upe/retarget/foot_lock.hpp"
#include "upe/rotation.hpp"

namespace {

struct Leg {
  upe::Skeleton s;
  upe::LegChain chain;
  std::vector<glm::quat> local;
  explicit Leg(bool twist_bone) {
    const int pelvis = s.add_joint("pelvis", -1, {0, 0.95f, 0});
    const int hip = s.add_joint("hip", pelvis, {0.09f, -0.05f, 0});
    int above_knee = hip;
    if (twist_bone) above_knee = s.add_joint("thigh_twist", hip, {0, -0.2f, 0.01f});
    const int knee = s.add_joint("knee", above_knee, {0, twist_bone ? -0.25f : -0.45f, 0});
    const int ankle = s.add_joint("ankle", knee, {0, -0.42f, -0.01f});
    const int toe = s.add_joint("toe", ankle, {0, -0.06f, 0.13f});
    s.add_joint("other_leg", pelvis, {-0.09f, -0.5f, 0});
    chain = {hip, knee, ankle, toe};
    local.assign(std::size_t(s.joint_count()), glm::quat(1, 0, 0, 0));
    local[std::size_t(knee)] = upe::quat_from_axis_angle({1, 0, 0}, 0.3f);  // slightly bent, forward
    if (twist_bone) local[std::size_t(above_knee)] = upe::quat_from_axis_angle({0, 1, 0}, 0.4f);
  }
  std::vector<glm::vec3> fk(const std::vector<glm::quat>& q) const {
    std::vector<glm::vec3> p(q.size());
    const glm::vec3 root(0, 0.95f, 0);
    upe::FkJob job{&s, 1, q, upe::Span<const glm::vec3>(&root, 1), {}, p, {}};
    REQUIRE(job.run().is_ok());
    return p;
  }
};

}  // namespace

TEST_CASE("leg IK: reachable ankle targets are hit exactly, the toe aims, bones keep their lengths") {
  for (bool twist : {false, true}) {
    Leg leg(twist);
    REQUIRE(upe::leg_chain_valid(leg.s, leg.chain));
    const std::vector<glm::vec3> p0 = leg.fk(leg.local);
    const glm::vec3 hip = p0[std::size_t(leg.chain.hip)];
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    std::vector<glm::vec3> pos(p0.size());
    std::vector<glm::quat> rot(p0.size());
    int solved = 0;
    for (int trial = 0; trial < 200; ++trial) {
      // Targets inside the reach (0.3 .. 0.85 m from the hip) around the rest ankle.
      glm::vec3 t = p0[std::size_t(leg.chain.ankle)] + 0.35f * glm::vec3(u(rng), u(rng), u(rng));
      const float r = glm::length(t - hip);
      if (r < 0.3f || r > 0.85f) continue;
      const glm::vec3 toe_t = t + glm::normalize(glm::vec3(0.1f * u(rng), -0.4f, 1.0f)) * 0.2f;
      std::vector<glm::quat> q = leg.local;
      REQUIRE(upe::solve_leg(leg.s, leg.chain, t, &toe_t, {0, 0.95f, 0}, q, pos, rot).is_ok());
      const std::vector<glm::vec3> p = leg.fk(q);  // independent of the solver's own scratch
      CAPTURE(twist);
      CAPTURE(trial);
      CHECK(glm::length(p[std::size_t(leg.chain.ankle)] - t) < 1e-4f);
      const glm::vec3 v0 = glm::normalize(p[std::size_t(leg.chain.toe)] - p[std::size_t(leg.chain.ankle)]);
      const glm::vec3 v1 = glm::normalize(toe_t - t);
      CHECK(glm::dot(v0, v1) > 1.0f - 1e-5f);
      for (int j = 1; j < leg.s.joint_count(); ++j) {
        const int par = leg.s.parents[std::size_t(j)];
        CHECK(std::fabs(glm::length(p[std::size_t(j)] - p[std::size_t(par)]) -
                        glm::length(p0[std::size_t(j)] - p0[std::size_t(par)])) < 1e-5f);
      }
      // Joints outside the leg do not move.
      const std::size_t other = std::size_t(leg.s.find("other_leg"));
      CHECK(glm::length(p[other] - p0[other]) < 1e-6f);
      ++solved;
    }
    CHECK(solved > 50);
  }
}

TEST_CASE("leg IK: out of reach stretches toward the target; a straight leg bends its knee forward") {
  Leg leg(false);
  const std::vector<glm::vec3> p0 = leg.fk(leg.local);
  const glm::vec3 hip = p0[std::size_t(leg.chain.hip)];
  std::vector<glm::vec3> pos(p0.size());
  std::vector<glm::quat> rot(p0.size());
  std::vector<glm::quat> q = leg.local;
  const glm::vec3 far = hip + glm::vec3(0.3f, -2.0f, 0.4f);
  REQUIRE(upe::solve_leg(leg.s, leg.chain, far, nullptr, {0, 0.95f, 0}, q, pos, rot).is_ok());
  std::vector<glm::vec3> p = leg.fk(q);
  const glm::vec3 ha = p[std::size_t(leg.chain.ankle)] - hip;
  CHECK(glm::length(ha) == doctest::Approx(0.87f * (1.0f - 1e-4f)).epsilon(1e-3));
  CHECK(glm::dot(glm::normalize(ha), glm::normalize(far - hip)) > 1.0f - 1e-5f);
  // From straight down (knee unbent), pull the ankle up: the knee must go forward (+Z).
  q.assign(q.size(), glm::quat(1, 0, 0, 0));
  const glm::vec3 up = hip + glm::vec3(0, -0.6f, 0);
  REQUIRE(upe::solve_leg(leg.s, leg.chain, up, nullptr, {0, 0.95f, 0}, q, pos, rot).is_ok());
  p = leg.fk(q);
  CHECK(glm::length(p[std::size_t(leg.chain.ankle)] - up) < 1e-4f);
  CHECK(p[std::size_t(leg.chain.knee)].z > hip.z + 0.05f);
  // A chain that is not one is refused.
  CHECK_FALSE(upe::leg_chain_valid(leg.s, {leg.chain.knee, leg.chain.hip, leg.chain.ankle, -1}));
  CHECK_FALSE(upe::leg_chain_valid(leg.s, {leg.chain.hip, leg.chain.knee, leg.s.find("other_leg"), -1}));
}

TEST_CASE("legs_from_map: the mapped hip, knee, ankle and toe of each side, or no chain") {
  Leg leg(true);  // the thigh twist bone sits between hip and knee: still a chain
  upe::JointMap m;
  m[upe::AnchorJoint::left_hip] = leg.chain.hip;
  m[upe::AnchorJoint::left_knee] = leg.chain.knee;
  m[upe::AnchorJoint::left_ankle] = leg.chain.ankle;
  m[upe::AnchorJoint::left_foot] = leg.chain.toe;
  // Right side mapped out of order (ankle is not below the knee): no chain.
  m[upe::AnchorJoint::right_hip] = leg.chain.hip;
  m[upe::AnchorJoint::right_knee] = leg.chain.ankle;
  m[upe::AnchorJoint::right_ankle] = leg.chain.knee;
  upe::LegChain legs[2];
  legs[1] = leg.chain;  // stale contents must be cleared
  upe::legs_from_map(leg.s, m, legs);
  CHECK(legs[0].hip == leg.chain.hip);
  CHECK(legs[0].knee == leg.chain.knee);
  CHECK(legs[0].ankle == leg.chain.ankle);
  CHECK(legs[0].toe == leg.chain.toe);
  CHECK(legs[1].hip == -1);
  m[upe::AnchorJoint::left_hip] = -1;  // an unmapped hip
  upe::legs_from_map(leg.s, m, legs);
  CHECK(legs[0].hip == -1);
}
