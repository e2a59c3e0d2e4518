// Forward kinematics: local rotations + root translation -> world (model-space)
// joint positions and rotations, in one linear pass over the depth-first joint
// order. A job in the ozz style: fill the spans, call validate() once when the
// buffers are set up, then run() every frame. No heap allocation; about 1.5 KiB
// of stack for any skeleton (safe on job-system fibres).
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
      // Without world_rotations, run_one keeps the parents' on a small stack.
      glm::quat* out_q = world_rotations.empty() ? nullptr : world_rotations.data() + base;
      UPE_TRY(run_one(n, parents, local_q, local_t, root_translations.empty() ? nullptr : &root_translations[b], out_p,
                      out_q));
    }
    return Status::ok();
  }

 private:
  // 0: ok, 1: non-finite, 2: zero. The one normalisation every path uses.
  static int normalise(const glm::quat& q_in, glm::quat& out) {
    glm::quat q = q_in;
    if (!is_finite(q)) return 1;
    float len2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    if (!std::isfinite(len2)) {
      // Finite but huge components: the squared length overflowed. Scale down first.
      const float m = std::max(std::max(std::abs(q.w), std::abs(q.x)), std::max(std::abs(q.y), std::abs(q.z)));
      q = q * (1.0f / m);
      len2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    }
    if (!(len2 > 1e-12f)) return 2;
    out = q * (1.0f / std::sqrt(len2));
    return 0;
  }

  [[nodiscard]] static Status normalised(const glm::quat& q_in, int joint, glm::quat& out) {
    const int r = normalise(q_in, out);
    if (r == 1) return Status::error(ErrorCode::non_finite, "FkJob: local rotation of joint %d is non-finite", joint);
    if (r == 2) return Status::error(ErrorCode::non_finite, "FkJob: local rotation of joint %d is zero", joint);
    return Status::ok();
  }

  // Without a caller buffer for world rotations, the pass keeps those of the
  // current chain (the path from a root to the last joint, at most kChain
  // deep): in depth-first order a joint's parent is on it, so FK stays one
  // linear pass with about 1.3 KiB of stack (job-system fibres may have 16 KiB
  // in all). A parent that is not there (a chain deeper than kChain, or joints
  // in an order that is not depth-first: validation asks only for parents
  // before children) is recomputed from its root by the same products.
  static constexpr int kChain = 64;
  struct Chain {
    glm::quat rotation[kChain];
    int joint[kChain];
    int count = 0;
    // Pops down to `p`; false when `p` is not on the chain (it is then empty).
    bool find(int p, glm::quat& out) {
      while (count > 0 && joint[count - 1] != p) --count;
      if (count == 0) return false;
      out = rotation[count - 1];
      return true;
    }
    void push(int j, const glm::quat& w) {
      if (count == kChain) count = 0;  // deeper than kChain: start over (parents are recomputed)
      joint[count] = j;
      rotation[count] = w;
      ++count;
    }
  };

  // World rotation of joint `a` (an earlier joint of this pass, so its chain's
  // rotations normalise), folded from its root exactly as the pass does:
  // W_root = q_root, W_c = W_parent * q_c. Chunks of kChain ancestors.
  static glm::quat world_rotation_of(int a, const int* parents, const glm::quat* local_q) {
    int depth = 0;
    for (int x = parents[a]; x >= 0; x = parents[x]) ++depth;
    int ids[kChain];
    glm::quat w(1, 0, 0, 0);
    for (int done = 0; done <= depth;) {
      const int chunk = std::min(kChain, depth + 1 - done);
      int x = a;  // the ancestor at depth done + chunk - 1
      for (int k = 0; k < depth - (done + chunk - 1); ++k) x = parents[x];
      for (int i = chunk - 1; i >= 0; --i) {
        ids[i] = x;
        x = parents[x];
      }
      for (int i = 0; i < chunk; ++i) {
        glm::quat q(1, 0, 0, 0);
        static_cast<void>(normalise(local_q[ids[i]], q));
        w = done + i == 0 ? q : w * q;
      }
      done += chunk;
    }
    return w;
  }

  [[nodiscard]] static Status run_one(int n, const int* parents, const glm::quat* local_q, const glm::vec3* local_t,
                                      const glm::vec3* root_t, glm::vec3* out_p, glm::quat* out_q) {
    Chain chain;  // used only when out_q is null
    for (int j = 0; j < n; ++j) {
      glm::quat q(1, 0, 0, 0);  // set by normalised(); initialised for GCC -O3 -Wmaybe-uninitialized
      UPE_TRY(normalised(local_q[j], j, q));
      glm::vec3 t = (j == 0 && root_t != nullptr) ? *root_t : local_t[j];
      if (!is_finite(t)) return Status::error(ErrorCode::non_finite, "FkJob: translation of joint %d is non-finite", j);
      const int p = parents[j];
      if (p >= j)  // cheap, and it keeps an unvalidated skeleton from looping or reading ahead
        return Status::error(ErrorCode::bad_skeleton, "FkJob: joint %d has parent %d (validate the skeleton first)", j,
                             p);
      glm::quat w(1, 0, 0, 0);
      if (p < 0) {
        w = q;
        out_p[j] = t;
      } else {
        glm::quat wp(1, 0, 0, 0);
        if (out_q != nullptr) {
          wp = out_q[p];
        } else if (!chain.find(p, wp)) {
          wp = world_rotation_of(p, parents, local_q);
          chain.push(p, wp);
        }
        w = wp * q;
        out_p[j] = out_p[p] + wp * t;
      }
      if (out_q != nullptr) {
        out_q[j] = w;
      } else {
        if (p < 0) chain.count = 0;
        chain.push(j, w);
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
