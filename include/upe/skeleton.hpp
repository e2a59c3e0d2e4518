// A skeleton: joints with names, parent indices in depth-first order (every
// parent before its children), and the rest local transform of each joint.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/rotation.hpp"
#include "upe/status.hpp"

namespace upe {

struct Skeleton {
  static constexpr int kMaxJoints = 1024;

  std::vector<std::string> names;
  std::vector<int> parents;                  // -1 for a root; parents[j] < j otherwise
  std::vector<glm::vec3> rest_translations;  // local, relative to the parent, metres
  std::vector<glm::quat> rest_rotations;     // local, unit quaternions

  [[nodiscard]] int joint_count() const { return static_cast<int>(parents.size()); }

  // Index of the joint with this exact name, or -1.
  [[nodiscard]] int find(std::string_view name) const {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == name) return static_cast<int>(i);
    return -1;
  }

  // Appends a joint and returns its index (for builders and readers).
  int add_joint(std::string name, int parent, const glm::vec3& rest_translation,
                const glm::quat& rest_rotation = glm::quat(1, 0, 0, 0)) {
    names.push_back(std::move(name));
    parents.push_back(parent);
    rest_translations.push_back(rest_translation);
    rest_rotations.push_back(rest_rotation);
    return joint_count() - 1;
  }
};

// Checks everything FK and the models rely on. Never crashes on bad data.
[[nodiscard]] inline Status validate_skeleton(const Skeleton& s) {
  const std::size_t n = s.parents.size();
  if (n == 0) return Status::error(ErrorCode::bad_skeleton, "skeleton has no joints");
  if (n > static_cast<std::size_t>(Skeleton::kMaxJoints))
    return Status::error(ErrorCode::too_many_joints, "skeleton has %zu joints, the maximum is %d", n,
                         Skeleton::kMaxJoints);
  if (s.names.size() != n || s.rest_translations.size() != n || s.rest_rotations.size() != n)
    return Status::error(ErrorCode::bad_skeleton,
                         "skeleton arrays disagree: %zu parents, %zu names, %zu translations, %zu rotations", n,
                         s.names.size(), s.rest_translations.size(), s.rest_rotations.size());
  if (s.parents[0] != -1)
    return Status::error(ErrorCode::bad_skeleton, "joint 0 ('%s') must be a root (parent -1), has parent %d",
                         s.names[0].c_str(), s.parents[0]);
  for (std::size_t j = 0; j < n; ++j) {
    const int p = s.parents[j];
    // parent < child rules out cycles and guarantees one linear FK pass.
    if (p < -1 || p >= static_cast<int>(j))
      return Status::error(ErrorCode::bad_skeleton,
                           "joint %zu ('%s') has parent %d: parents must come before children (depth-first order)", j,
                           s.names[j].c_str(), p);
    if (s.names[j].empty()) return Status::error(ErrorCode::bad_skeleton, "joint %zu has an empty name", j);
    if (!is_finite(s.rest_translations[j]))
      return Status::error(ErrorCode::non_finite, "joint %zu ('%s') has a non-finite rest translation", j,
                           s.names[j].c_str());
    const glm::quat& q = s.rest_rotations[j];
    if (!is_finite(q))
      return Status::error(ErrorCode::non_finite, "joint %zu ('%s') has a non-finite rest rotation", j,
                           s.names[j].c_str());
    const float len2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    if (len2 < 0.98f || len2 > 1.02f)
      return Status::error(ErrorCode::bad_skeleton,
                           "joint %zu ('%s') rest rotation is not a unit quaternion (|q|^2=%g)", j, s.names[j].c_str(),
                           static_cast<double>(len2));
  }
  for (std::size_t j = 0; j < n; ++j)
    for (std::size_t k = j + 1; k < n; ++k)
      if (s.names[j] == s.names[k])
        return Status::error(ErrorCode::bad_skeleton, "joint name '%s' is used twice (joints %zu and %zu)",
                             s.names[j].c_str(), j, k);
  return Status::ok();
}

}  // namespace upe
