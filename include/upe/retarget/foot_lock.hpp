// Foot contact pinning shared by the module and the module-less (mapped)
// target paths: while the source foot is planted the target foot stays where
// it landed; after lift-off it eases back onto the prediction over a few frames.
#pragma once

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "upe/ik/leg_ik.hpp"
#include "upe/retarget/joint_map.hpp"

namespace upe {

// The left and right legs of a mapped skeleton (anchor hip, knee, ankle, toe
// base of each side); a leg that is not a parent chain in `s` keeps
// hip = -1, and gets no leg IK.
inline void legs_from_map(const Skeleton& s, const JointMap& m, LegChain (&legs)[2]) {
  for (int side = 0; side < 2; ++side) {
    const LegChain c{m[anchor_side(AnchorJoint::left_hip, side)], m[anchor_side(AnchorJoint::left_knee, side)],
                     m[anchor_side(AnchorJoint::left_ankle, side)], m[anchor_side(AnchorJoint::left_foot, side)]};
    legs[side] = leg_chain_valid(s, c) ? c : LegChain();
  }
}

struct FootLock {
  bool locked = false;
  int release_left = 0;    // frames of easing left after lift-off
  glm::vec3 pos{0.0f};     // where the foot is pinned (world)
  glm::vec3 offset{0.0f};  // pin - prediction at lift-off, eased out
};

// Where the foot goes this frame. `leash`: the pin never pulls the foot
// further than this from the prediction (it is dragged along instead), so an
// unreachable pin cannot wreck the leg.
[[nodiscard]] inline glm::vec3 foot_lock_step(FootLock& lock, const glm::vec3& predicted, bool planted,
                                              int release_frames, float leash) {
  const float ease = 1.0f / float(release_frames + 1);
  if (planted) {
    if (!lock.locked) {
      // Start where the foot is now (including a release still easing out).
      lock.pos =
          predicted + (lock.release_left > 0 ? lock.offset * (float(lock.release_left) * ease) : glm::vec3(0.0f));
      lock.locked = true;
    }
    lock.release_left = 0;
    const glm::vec3 d = lock.pos - predicted;
    const float dl = glm::length(d);
    if (dl > leash) lock.pos = predicted + d * (leash / dl);
    return lock.pos;
  }
  if (lock.locked) {
    lock.locked = false;
    lock.offset = lock.pos - predicted;
    lock.release_left = release_frames;
  }
  if (lock.release_left > 0) {
    const glm::vec3 want = predicted + lock.offset * (float(lock.release_left) * ease);
    --lock.release_left;
    return want;
  }
  return predicted;
}

}  // namespace upe
