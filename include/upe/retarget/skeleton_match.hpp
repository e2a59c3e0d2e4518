// Is a file's skeleton the skeleton a module was trained on? Same tree, joint
// names that name the same joints, and rest geometry that agrees up to a
// constant rotation of each joint's frame (exporters differ in bone axes, baked
// joint orients and rest poses; the motion in world space does not).
//
// With G the module's world rotations and G' the file's, the frames relate by
// constants C_j: G'_j = G_j C_j. Then offsets are o_k = C_j o'_k (k a child of
// j) and local rotations L'_j = C_p^T L_j C_j (a root: L'_r = L_r C_r), which
// keep every joint where the module puts it. C_j is solved from the rest
// offsets of j's children: two or more children fix it (the rotation that best
// maps their directions, Wahba's problem); one child fixes it up
// to a twist about the bone, taken as the parent's C corrected by the shortest
// arc (the twist never moves a joint); a leaf takes its parent's C. The match
// fails when the angles between a joint's children disagree by more than
// `max_residual_deg` (then the rest shapes differ, not just the frames).
//
// Load time only (allocates); convert_rotations runs per frame without
// allocation.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "upe/retarget/joint_map.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

struct SkeletonMatch {
  bool matches = false;
  bool same_names = false;       // every joint name equal (else matched by the joints they name)
  bool frames_differ = false;    // some C_j is more than `identity_deg` from the identity
  std::vector<glm::quat> c;      // C_j per joint (file frame -> module frame, see above)
  float worst_residual_deg = 0;  // the largest child-direction disagreement after C
  int worst_joint = -1;
  float largest_turn_deg = 0;  // the largest |C_j| angle
  std::string why;             // when !matches: what disagrees
};

namespace skeleton_match_detail {

[[nodiscard]] inline float angle_deg(const glm::vec3& a, const glm::vec3& b) {
  const float d = glm::dot(glm::normalize(a), glm::normalize(b));
  return std::acos(d > 1.0f ? 1.0f : (d < -1.0f ? -1.0f : d)) * 57.29577951f;
}

// The rotation taking unit a to unit b by the shortest arc.
[[nodiscard]] inline glm::quat shortest_arc(const glm::vec3& a, const glm::vec3& b) {
  const float d = glm::dot(a, b);
  if (d < -0.999999f) {  // opposite: half a turn about any axis perpendicular to a
    glm::vec3 axis = glm::cross(glm::vec3(1, 0, 0), a);
    if (glm::dot(axis, axis) < 1e-6f) axis = glm::cross(glm::vec3(0, 1, 0), a);
    return glm::angleAxis(3.14159265f, glm::normalize(axis));
  }
  const glm::vec3 c = glm::cross(a, b);
  return glm::normalize(glm::quat(1.0f + d, c.x, c.y, c.z));
}

// The rotation C minimising sum_k w_k |C s_k - d_k|^2 (Wahba's problem), by
// Horn's quaternion method: the eigenvector of the largest eigenvalue of a
// symmetric 4x4 matrix, found by cyclic Jacobi rotations (double precision).
struct Wahba {
  double k[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};  // sum w s d^T
  void add(const glm::vec3& s, const glm::vec3& d, double w) {
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) k[a][b] += w * double(s[a]) * double(d[b]);
  }
  [[nodiscard]] glm::quat solve() const {
    const double sxx = k[0][0], sxy = k[0][1], sxz = k[0][2], syx = k[1][0], syy = k[1][1], syz = k[1][2],
                 szx = k[2][0], szy = k[2][1], szz = k[2][2];
    double n[4][4] = {{sxx + syy + szz, syz - szy, szx - sxz, sxy - syx},
                      {syz - szy, sxx - syy - szz, sxy + syx, szx + sxz},
                      {szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy},
                      {sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz}};
    double v[4][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};
    for (int sweep = 0; sweep < 32; ++sweep) {
      double off = 0.0;
      for (int p = 0; p < 4; ++p)
        for (int q = p + 1; q < 4; ++q) off += n[p][q] * n[p][q];
      if (off < 1e-30) break;
      for (int p = 0; p < 4; ++p)
        for (int q = p + 1; q < 4; ++q) {
          if (std::abs(n[p][q]) < 1e-300) continue;
          const double theta = (n[q][q] - n[p][p]) / (2.0 * n[p][q]);
          const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
          const double c = 1.0 / std::sqrt(t * t + 1.0), sn = t * c;
          for (int r = 0; r < 4; ++r) {  // n = J^T n J
            const double a = n[r][p], b = n[r][q];
            n[r][p] = c * a - sn * b;
            n[r][q] = sn * a + c * b;
          }
          for (int r = 0; r < 4; ++r) {
            const double a = n[p][r], b = n[q][r];
            n[p][r] = c * a - sn * b;
            n[q][r] = sn * a + c * b;
          }
          for (int r = 0; r < 4; ++r) {
            const double a = v[r][p], b = v[r][q];
            v[r][p] = c * a - sn * b;
            v[r][q] = sn * a + c * b;
          }
        }
    }
    int best = 0;
    for (int i = 1; i < 4; ++i)
      if (n[i][i] > n[best][best]) best = i;
    return glm::normalize(glm::quat(static_cast<float>(v[0][best]), static_cast<float>(v[1][best]),
                                    static_cast<float>(v[2][best]), static_cast<float>(v[3][best])));
  }
};

}  // namespace skeleton_match_detail

// Compares `file` with the `module` skeleton. Not matching is not an error:
// out.matches says it and out.why says why. Errors are for invalid skeletons.
[[nodiscard]] inline Status match_skeleton(const Skeleton& module, const Skeleton& file, SkeletonMatch& out,
                                           float max_residual_deg = 15.0f, float identity_deg = 5.0f) {
  using namespace skeleton_match_detail;
  out = SkeletonMatch{};
  UPE_TRY(validate_skeleton(module));
  UPE_TRY(validate_skeleton(file));
  const std::size_t n = module.parents.size();
  if (file.parents != module.parents) {
    out.why = "the joint tree differs (" + std::to_string(file.parents.size()) + " joints, the module has " +
              std::to_string(n) + ")";
    return Status::ok();
  }
  out.same_names = file.names == module.names;
  if (!out.same_names) {
    // Other names for the same joints: no joint may name one body joint in
    // one skeleton and another body joint in the other (a scheme may leave a
    // joint unnamed: Mixamo has one neck where CMU has two).
    JointMap a, b;
    if (!map_joints_by_name(module, {}, a) || !map_joints_by_name(file, {}, b)) {
      out.why = "the joint names differ and do not name the body joints";
      return Status::ok();
    }
    std::vector<int> role_a(n, -1), role_b(n, -1);
    for (int k = 0; k < kAnchorJointCount; ++k) {
      if (a.joint[k] >= 0) role_a[static_cast<std::size_t>(a.joint[k])] = k;
      if (b.joint[k] >= 0) role_b[static_cast<std::size_t>(b.joint[k])] = k;
    }
    for (std::size_t j = 0; j < n; ++j)
      if (role_a[j] >= 0 && role_b[j] >= 0 && role_a[j] != role_b[j]) {
        out.why = "the joint names differ: '" + file.names[j] + "' is the " + kAnchorJointNames[role_b[j]] +
                  " here, '" + module.names[j] + "' the " + kAnchorJointNames[role_a[j]] + " in the module";
        return Status::ok();
      }
  }
  constexpr float kMinLength = 1e-5f;
  out.c.assign(n, glm::quat(1, 0, 0, 0));
  std::vector<int> first_child(n, -1), next_sibling(n, -1), last_child(n, -1);
  for (std::size_t j = 1; j < n; ++j) {
    const int p = module.parents[j];
    if (p < 0) continue;
    const std::size_t pp = static_cast<std::size_t>(p);
    if (first_child[pp] < 0)
      first_child[pp] = static_cast<int>(j);
    else
      next_sibling[static_cast<std::size_t>(last_child[pp])] = static_cast<int>(j);
    last_child[pp] = static_cast<int>(j);
  }
  for (std::size_t j = 0; j < n; ++j) {  // parents first: C_p is known
    const int p = module.parents[j];
    const glm::quat cp = p < 0 ? glm::quat(1, 0, 0, 0) : out.c[static_cast<std::size_t>(p)];
    // Children with a bone in both skeletons; the longest first.
    int longest = -1;
    for (int k = first_child[j]; k >= 0; k = next_sibling[static_cast<std::size_t>(k)]) {
      const std::size_t kk = static_cast<std::size_t>(k);
      if (glm::length(module.rest_translations[kk]) < kMinLength ||
          glm::length(file.rest_translations[kk]) < kMinLength)
        continue;
      if (longest < 0 || glm::length(module.rest_translations[kk]) >
                             glm::length(module.rest_translations[static_cast<std::size_t>(longest)]))
        longest = k;
    }
    if (longest < 0) {
      out.c[j] = cp;
      continue;
    }
    const glm::vec3 d1 = glm::normalize(module.rest_translations[static_cast<std::size_t>(longest)]);
    const glm::vec3 s1 = glm::normalize(file.rest_translations[static_cast<std::size_t>(longest)]);
    // Two or more bones: Wahba over their directions, with a faint pull
    // towards the parent's C so that nearly parallel bones do not decide the
    // twist alone. One bone: the parent's C turned onto it by the shortest arc.
    Wahba wahba;
    int bones = 0;
    for (int k = first_child[j]; k >= 0; k = next_sibling[static_cast<std::size_t>(k)]) {
      const std::size_t kk = static_cast<std::size_t>(k);
      if (glm::length(module.rest_translations[kk]) < kMinLength ||
          glm::length(file.rest_translations[kk]) < kMinLength)
        continue;
      wahba.add(glm::normalize(file.rest_translations[kk]), glm::normalize(module.rest_translations[kk]), 1.0);
      ++bones;
    }
    glm::quat c;
    if (bones >= 2) {
      for (int a = 0; a < 3; ++a) {
        glm::vec3 e(0.0f);
        e[a] = 1.0f;
        wahba.add(e, cp * e, 1e-6);
      }
      c = wahba.solve();
    } else {
      c = glm::normalize(shortest_arc(glm::normalize(cp * s1), d1) * cp);
    }
    out.c[j] = c;
    for (int k = first_child[j]; k >= 0; k = next_sibling[static_cast<std::size_t>(k)]) {
      const std::size_t kk = static_cast<std::size_t>(k);
      if (glm::length(module.rest_translations[kk]) < kMinLength ||
          glm::length(file.rest_translations[kk]) < kMinLength)
        continue;
      const float r = angle_deg(c * file.rest_translations[kk], module.rest_translations[kk]);
      if (r > out.worst_residual_deg) {
        out.worst_residual_deg = r;
        out.worst_joint = k;
      }
    }
  }
  for (const glm::quat& c : out.c) {
    const float w = std::abs(c.w) > 1.0f ? 1.0f : std::abs(c.w);
    const float a = 2.0f * std::acos(w) * 57.29577951f;
    if (a > out.largest_turn_deg) out.largest_turn_deg = a;
  }
  out.frames_differ = out.largest_turn_deg > identity_deg;
  if (out.worst_residual_deg > max_residual_deg) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "the rest shapes differ: the bone to '%s' is %.1f degrees off once the frames agree",
                  file.names[static_cast<std::size_t>(out.worst_joint)].c_str(),
                  static_cast<double>(out.worst_residual_deg));
    out.why = buf;
    return Status::ok();
  }
  out.matches = true;
  return Status::ok();
}

// The file skeleton with each offset in the module's frames (o = C_p o'): its
// own proportions, the module's bone axes. Rest rotations are kept.
[[nodiscard]] inline Skeleton in_module_frames(const SkeletonMatch& m, const Skeleton& file) {
  Skeleton s = file;
  for (std::size_t j = 0; j < s.parents.size() && j < m.c.size(); ++j) {
    const int p = s.parents[j];
    if (p >= 0) s.rest_translations[j] = m.c[static_cast<std::size_t>(p)] * file.rest_translations[j];
  }
  return s;
}

// Local rotations in the file's frames -> the module's (L_j = C_p L'_j C_j^T),
// one frame in place. No allocation.
[[nodiscard]] inline Status to_module_frames(const SkeletonMatch& m, Span<const int> parents, Span<glm::quat> local) {
  const std::size_t n = parents.size();
  if (m.c.size() != n || local.size() != n)
    return Status::error(ErrorCode::size_mismatch,
                         "to_module_frames: %zu rotations, %zu parents, the match has %zu joints", local.size(), n,
                         m.c.size());
  for (std::size_t j = 0; j < n; ++j) {
    const int p = parents[j];
    const glm::quat cp = p < 0 ? glm::quat(1, 0, 0, 0) : m.c[static_cast<std::size_t>(p)];
    local[j] = glm::normalize(cp * local[j] * glm::conjugate(m.c[j]));
  }
  return Status::ok();
}

// Local rotations in the module's frames -> the file's (L'_j = C_p^T L_j C_j),
// one frame of `parents.size()` joints in place. No allocation.
[[nodiscard]] inline Status to_file_frames(const SkeletonMatch& m, Span<const int> parents, Span<glm::quat> local) {
  const std::size_t n = parents.size();
  if (m.c.size() != n || local.size() != n)
    return Status::error(ErrorCode::size_mismatch,
                         "to_file_frames: %zu rotations, %zu parents, the match has %zu joints", local.size(), n,
                         m.c.size());
  for (std::size_t j = 0; j < n; ++j) {
    const int p = parents[j];
    const glm::quat cp = p < 0 ? glm::quat(1, 0, 0, 0) : m.c[static_cast<std::size_t>(p)];
    local[j] = glm::normalize(glm::conjugate(cp) * local[j] * m.c[j]);
  }
  return Status::ok();
}

}  // namespace upe
