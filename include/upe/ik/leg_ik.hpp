// Analytic two-bone leg IK for planted feet, run after the gradient refiner.
//
// The refiner is a least-squares fit over every joint: its pinned feet still
// move by the residual of the rest of the body (centimetres with a weak
// module), and summed over a contact that residual is foot slide. This puts
// the ankle exactly on its pin when the leg can reach it: bend the knee in the
// leg's current plane until the hip-ankle distance is right, swing the thigh
// so the ankle lands on the pin (law of cosines, as in the classic two-joint
// solution), then turn the ankle so the toe points at its own pin. Joints
// between hip and knee or knee and ankle (twist bones) just ride along.
//
// Everything is in one frame: the positions FK gives for `local` with the
// root at `root`, the same frame as the targets. No allocation: the caller
// passes FK scratch.
#pragma once

#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include <algorithm>
#include <cmath>

#include "upe/fk.hpp"
#include "upe/rotation.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

struct LegChain {
  int hip = -1, knee = -1, ankle = -1, toe = -1;  // toe may be -1 (no aim)
};

namespace detail {
[[nodiscard]] inline bool is_ancestor(const Skeleton& s, int ancestor, int j) {
  for (int p = j; p >= 0; p = s.parents[static_cast<std::size_t>(p)])
    if (p == ancestor && p != j) return true;
  return false;
}

// Rotates joint j's subtree by the world-space rotation d about j's position:
// W_j' = d W_j, so L_j' = W_parent^-1 d W_parent L_j.
inline void apply_world_delta(const Skeleton& s, int j, const glm::quat& d, Span<const glm::quat> world_rot,
                              Span<glm::quat> local) {
  const int p = s.parents[static_cast<std::size_t>(j)];
  const glm::quat wp = p >= 0 ? world_rot[static_cast<std::size_t>(p)] : glm::quat(1, 0, 0, 0);
  glm::quat& l = local[static_cast<std::size_t>(j)];
  l = glm::normalize(glm::conjugate(wp) * d * wp * l);
}

// The shortest rotation taking unit a onto unit b (identity when either is degenerate).
[[nodiscard]] inline glm::quat rotation_between(const glm::vec3& a, const glm::vec3& b) {
  const float c = glm::dot(a, b);
  const glm::vec3 axis = glm::cross(a, b);
  const float s = glm::length(axis);
  if (!(s > 1e-7f)) return glm::quat(1, 0, 0, 0);  // parallel (or anti-parallel: left alone)
  return quat_from_axis_angle(axis / s, std::atan2(s, c));
}

[[nodiscard]] inline float angle_between(const glm::vec3& a, const glm::vec3& b) {
  return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}
}  // namespace detail

// hip, knee and ankle must be a chain (each an ancestor of the next); toe a
// descendant of ankle, or -1.
[[nodiscard]] inline bool leg_chain_valid(const Skeleton& s, const LegChain& c) {
  const int n = s.joint_count();
  if (c.hip < 0 || c.knee < 0 || c.ankle < 0 || c.hip >= n || c.knee >= n || c.ankle >= n || c.toe >= n) return false;
  if (!detail::is_ancestor(s, c.hip, c.knee) || !detail::is_ancestor(s, c.knee, c.ankle)) return false;
  return c.toe < 0 || detail::is_ancestor(s, c.ankle, c.toe);
}

// Moves the ankle onto ankle_target (clamped to the leg's reach) and, when
// toe_target is given and the chain has a toe, aims the toe at it. `pos` and
// `rot`: joint_count scratch each; on return they hold FK of the new pose.
[[nodiscard]] inline Status solve_leg(const Skeleton& s, const LegChain& c, const glm::vec3& ankle_target,
                                      const glm::vec3* toe_target, const glm::vec3& root, Span<glm::quat> local,
                                      Span<glm::vec3> pos, Span<glm::quat> rot) {
  auto fk = [&]() -> Status {
    FkJob job{&s, 1, local, Span<const glm::vec3>(&root, 1), {}, pos, rot};
    return job.run();
  };
  UPE_TRY(fk());
  const glm::vec3 a = pos[static_cast<std::size_t>(c.hip)], b = pos[static_cast<std::size_t>(c.knee)],
                  e = pos[static_cast<std::size_t>(c.ankle)];
  const float l1 = glm::length(b - a), l2 = glm::length(e - b);
  if (!(l1 > 1e-6f) || !(l2 > 1e-6f)) return Status::ok();  // zero-length thigh or shin: nothing to bend
  // Reach: strictly inside [|l1 - l2|, l1 + l2] so that the knee never locks straight.
  const float lo = std::fabs(l1 - l2) + 1e-4f * (l1 + l2), hi = (l1 + l2) * (1.0f - 1e-4f);
  const float d = std::clamp(glm::length(ankle_target - a), lo, hi);
  // The bend plane's normal; a straight leg bends its knee forward (+Z, the facing frame).
  glm::vec3 n = glm::cross(e - a, b - a);
  if (!(glm::length(n) > 1e-6f * l1 * l2)) n = glm::cross(e - a, glm::vec3(0, 0, 1));
  if (!(glm::length(n) > 1e-9f)) n = glm::vec3(1, 0, 0);
  n = glm::normalize(n);
  const float hip_now = detail::angle_between(e - a, b - a), knee_now = detail::angle_between(a - b, e - b);
  const float hip_want = std::acos(std::clamp((l1 * l1 + d * d - l2 * l2) / (2.0f * l1 * d), -1.0f, 1.0f));
  const float knee_want = std::acos(std::clamp((l1 * l1 + l2 * l2 - d * d) / (2.0f * l1 * l2), -1.0f, 1.0f));
  // Knee first (in the current frame), then the thigh: the hip turn keeps the
  // hip->ankle direction, the swing then lays it onto the target.
  detail::apply_world_delta(s, c.knee, quat_from_axis_angle(n, knee_want - knee_now), rot, local);
  const glm::quat hip_turn = quat_from_axis_angle(n, hip_want - hip_now);
  const glm::vec3 ae = glm::normalize(e - a), at = ankle_target - a;
  const glm::quat swing =
      glm::length(at) > 1e-6f ? detail::rotation_between(ae, glm::normalize(at)) : glm::quat(1, 0, 0, 0);
  detail::apply_world_delta(s, c.hip, swing * hip_turn, rot, local);
  UPE_TRY(fk());
  if (toe_target != nullptr && c.toe >= 0) {
    const glm::vec3 an = pos[static_cast<std::size_t>(c.ankle)];
    const glm::vec3 v0 = pos[static_cast<std::size_t>(c.toe)] - an, v1 = *toe_target - an;
    if (glm::length(v0) > 1e-6f && glm::length(v1) > 1e-6f) {
      detail::apply_world_delta(s, c.ankle, detail::rotation_between(glm::normalize(v0), glm::normalize(v1)), rot,
                                local);
      UPE_TRY(fk());
    }
  }
  return Status::ok();
}

}  // namespace upe
