// The anchor skeleton's joints: 52 joints in SMPL-H order, named as in
// training (anchor.NAMES, the core file's SKEL names). Every anchor index in
// the runtime is an AnchorJoint; kAnchorJointNames[i] is the name of joint i.
// Contract: training/MODULE_CONTRACT.md section 1
#pragma once

#include <string_view>

namespace upe {

enum class AnchorJoint : int {
  pelvis = 0,
  left_hip,
  right_hip,
  spine1,
  left_knee,
  right_knee,
  spine2,
  left_ankle,
  right_ankle,
  spine3,
  left_foot,  // toe base
  right_foot,
  neck,
  left_collar,
  right_collar,
  head,
  left_shoulder,
  right_shoulder,
  left_elbow,
  right_elbow,
  left_wrist,
  right_wrist,
  left_index1,  // the first finger joint: fingers are left_index1 .. right_thumb3
  left_index2,
  left_index3,
  left_middle1,
  left_middle2,
  left_middle3,
  left_pinky1,
  left_pinky2,
  left_pinky3,
  left_ring1,
  left_ring2,
  left_ring3,
  left_thumb1,
  left_thumb2,
  left_thumb3,
  right_index1,
  right_index2,
  right_index3,
  right_middle1,
  right_middle2,
  right_middle3,
  right_pinky1,
  right_pinky2,
  right_pinky3,
  right_ring1,
  right_ring2,
  right_ring3,
  right_thumb1,
  right_thumb2,
  right_thumb3,
  count
};

inline constexpr int kAnchorJointCount = static_cast<int>(AnchorJoint::count);  // 52

// The index of an anchor joint (into JointMap::joint, the anchor pose, kAnchorJointNames).
[[nodiscard]] constexpr int anchor_index(AnchorJoint a) { return static_cast<int>(a); }

// Body joints from the hips to the wrists come in left/right pairs, the right
// one right after the left: side 0 gives `left`, side 1 its right twin.
[[nodiscard]] constexpr AnchorJoint anchor_side(AnchorJoint left, int side) {
  return static_cast<AnchorJoint>(static_cast<int>(left) + side);
}

inline constexpr AnchorJoint kFirstFingerJoint = AnchorJoint::left_index1;

// The feet of foot contacts, in the order of RootMotion::contacts' bits:
// left ankle, right ankle, left toe base, right toe base.
inline constexpr int kFootCount = 4;
inline constexpr AnchorJoint kAnchorFeet[kFootCount] = {AnchorJoint::left_ankle, AnchorJoint::right_ankle,
                                                        AnchorJoint::left_foot, AnchorJoint::right_foot};

inline constexpr const char* kAnchorJointNames[kAnchorJointCount] = {
    "pelvis",        "left_hip",     "right_hip",    "spine1",       "left_knee",     "right_knee",
    "spine2",        "left_ankle",   "right_ankle",  "spine3",       "left_foot",     "right_foot",
    "neck",          "left_collar",  "right_collar", "head",         "left_shoulder", "right_shoulder",
    "left_elbow",    "right_elbow",  "left_wrist",   "right_wrist",  "left_index1",   "left_index2",
    "left_index3",   "left_middle1", "left_middle2", "left_middle3", "left_pinky1",   "left_pinky2",
    "left_pinky3",   "left_ring1",   "left_ring2",   "left_ring3",   "left_thumb1",   "left_thumb2",
    "left_thumb3",   "right_index1", "right_index2", "right_index3", "right_middle1", "right_middle2",
    "right_middle3", "right_pinky1", "right_pinky2", "right_pinky3", "right_ring1",   "right_ring2",
    "right_ring3",   "right_thumb1", "right_thumb2", "right_thumb3"};

namespace detail {
[[nodiscard]] constexpr bool anchor_names_complete() {
  for (const char* n : kAnchorJointNames)
    if (n == nullptr) return false;
  return true;
}
[[nodiscard]] constexpr bool anchor_name_is(AnchorJoint a, std::string_view name) {
  return std::string_view(kAnchorJointNames[anchor_index(a)]) == name;
}
}  // namespace detail
static_assert(detail::anchor_names_complete(), "one name per anchor joint");
static_assert(detail::anchor_name_is(AnchorJoint::right_wrist, "right_wrist") &&
                  detail::anchor_name_is(AnchorJoint::left_index1, "left_index1") &&
                  detail::anchor_name_is(AnchorJoint::right_thumb3, "right_thumb3"),
              "AnchorJoint and kAnchorJointNames in the same order");

[[nodiscard]] inline int anchor_joint_index(std::string_view name) {
  for (int i = 0; i < kAnchorJointCount; ++i)
    if (name == kAnchorJointNames[i]) return i;
  return -1;
}

}  // namespace upe
