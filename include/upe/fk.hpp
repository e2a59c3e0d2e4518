// Forward kinematics: local rotations + root translation -> world (model-space)
// joint positions and rotations, in one linear pass over the depth-first joint
// order. A job in the ozz style: fill the spans, call validate() once when the
// buffers are set up, then run() every frame. No heap allocation.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/rotation.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

struct FkJob {
  const Skeleton* skeleton = nullptr;  // must have passed validate_skeleton()
  int batch = 1;                       // poses (frames or characters) laid out one after another

  // batch * joint_count full local rotations (they replace the rest rotations).
  // They are normalised on the fly; a zero or non-finite quaternion is an error.
  Span<const glm::quat> local_rotations;
  // batch root translations for joint 0; empty: use joint 0's rest translation.
  Span<const glm::vec3> root_translations;
  // Optional batch * joint_count local translations; empty: rest translations
  // (joint 0 still takes root_translations when that is given).
  Span<const glm::vec3> local_translations;

  Span<glm::vec3> world_positions;  // batch * joint_count, written
  Span<glm::quat> world_rotations;  // optional: batch * joint_count, written when non-empty

  [[nodiscard]] Status validate() const {
    if (skeleton == nullptr) return Status::error(ErrorCode::invalid_argument, "FkJob: skeleton is null");
    const std::size_t n = static_cast<std::size_t>(skeleton->joint_count());
    if (n == 0 || skeleton->names.size() != n || skeleton->rest_translations.size() != n ||
        skeleton->rest_rotations.size() != n)
      return Status::error(ErrorCode::bad_skeleton, "FkJob: skeleton is empty or inconsistent (validate it first)");
    if (batch < 1) return Status::error(ErrorCode::invalid_argument, "FkJob: batch is %d, must be >= 1", batch);
    const std::size_t total = n * static_cast<std::size_t>(batch);
    if (local_rotations.size() != total)
      return Status::error(ErrorCode::size_mismatch, "FkJob: %zu local rotations given, expected %zu (%zu joints x %d)",
                           local_rotations.size(), total, n, batch);
    if (!root_translations.empty() && root_translations.size() != static_cast<std::size_t>(batch))
      return Status::error(ErrorCode::size_mismatch, "FkJob: %zu root translations given, expected %d",
                           root_translations.size(), batch);
    if (!local_translations.empty() && local_translations.size() != total)
      return Status::error(ErrorCode::size_mismatch, "FkJob: %zu local translations given, expected %zu",
                           local_translations.size(), total);
    if (world_positions.size() != total)
      return Status::error(ErrorCode::size_mismatch, "FkJob: world_positions holds %zu, expected %zu",
                           world_positions.size(), total);
    if (!world_rotations.empty() && world_rotations.size() != total)
      return Status::error(ErrorCode::size_mismatch, "FkJob: world_rotations holds %zu, expected %zu",
                           world_rotations.size(), total);
    return Status::ok();
  }

  // Writes world_positions (and world_rotations). On error nothing is guaranteed
  // about the outputs except that they hold finite values or their old contents.
  [[nodiscard]] Status run() const {
    UPE_TRY(validate());
    const int n = skeleton->joint_count();
    const int* parents = skeleton->parents.data();
    const glm::vec3* rest_t = skeleton->rest_translations.data();
    for (int b = 0; b < batch; ++b) {
      const std::size_t base = static_cast<std::size_t>(b) * static_cast<std::size_t>(n);
      const glm::quat* local_q = local_rotations.data() + base;
      const glm::vec3* local_t = local_translations.empty() ? rest_t : local_translations.data() + base;
      glm::vec3* out_p = world_positions.data() + base;
      // World rotations of parents are needed even when the caller does not keep them.
      glm::quat* out_q = world_rotations.empty() ? nullptr : world_rotations.data() + base;
      UPE_TRY(run_one(n, parents, local_q, local_t, root_translations.empty() ? nullptr : &root_translations[b], out_p,
                      out_q));
    }
    return Status::ok();
  }

 private:
  [[nodiscard]] static Status normalised(const glm::quat& q_in, int joint, glm::quat& out) {
    glm::quat q = q_in;
    if (!is_finite(q))
      return Status::error(ErrorCode::non_finite, "FkJob: local rotation of joint %d is non-finite", joint);
    float len2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    if (!std::isfinite(len2)) {
      // Finite but huge components: the squared length overflowed. Scale down first.
      const float m = std::max(std::max(std::abs(q.w), std::abs(q.x)), std::max(std::abs(q.y), std::abs(q.z)));
      q = q * (1.0f / m);
      len2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    }
    if (!(len2 > 1e-12f))
      return Status::error(ErrorCode::non_finite, "FkJob: local rotation of joint %d is zero", joint);
    out = q * (1.0f / std::sqrt(len2));
    return Status::ok();
  }

  [[nodiscard]] static Status run_one(int n, const int* parents, const glm::quat* local_q, const glm::vec3* local_t,
                                      const glm::vec3* root_t, glm::vec3* out_p, glm::quat* out_q_or_null) {
    // Without a caller buffer for rotations, keep them in a fixed stack array:
    // world rotations of parents are always needed (Skeleton::kMaxJoints bounds n).
    glm::quat stack_q[Skeleton::kMaxJoints];
    glm::quat* out_q = out_q_or_null != nullptr ? out_q_or_null : stack_q;
    for (int j = 0; j < n; ++j) {
      glm::quat q;
      UPE_TRY(normalised(local_q[j], j, q));
      glm::vec3 t = (j == 0 && root_t != nullptr) ? *root_t : local_t[j];
      if (!is_finite(t)) return Status::error(ErrorCode::non_finite, "FkJob: translation of joint %d is non-finite", j);
      const int p = parents[j];
      if (p < 0) {
        out_q[j] = q;
        out_p[j] = t;
      } else {
        out_q[j] = out_q[p] * q;
        out_p[j] = out_p[p] + out_q[p] * t;
      }
    }
    return Status::ok();
  }
};

// Convenience: the rest pose's local rotations of a skeleton, for callers that
// want to run FK at rest. Writes joint_count entries.
[[nodiscard]] inline Status rest_local_rotations(const Skeleton& s, Span<glm::quat> out) {
  if (out.size() != s.rest_rotations.size())
    return Status::error(ErrorCode::size_mismatch, "rest_local_rotations: buffer holds %zu, skeleton has %zu joints",
                         out.size(), s.rest_rotations.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = s.rest_rotations[i];
  return Status::ok();
}

}  // namespace upe
