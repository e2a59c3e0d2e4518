// Rotation conventions shared bit for bit with training/ (see docs in README "Conventions").
//
//  * Vectors are column vectors; a rotation matrix R maps child-space to parent-space: x_p = R * x_c.
//  * Right-handed coordinates; the character is Y-up and faces +Z, +X is the character's left.
//  * Quaternions are glm::quat (w, x, y, z), unit length, q * v * conj(q) == R * v.
//  * 6D ("continuous") representation: the first two COLUMNS of R, column 0 first:
//      r6 = [R00, R10, R20, R01, R11, R21]
//    (numpy: R[:, :2].T.reshape(6), with R[row, col]).
//  * 6D -> matrix by Gram-Schmidt in exactly this order:
//      b1 = a1 / |a1|;  b2 = a2 - dot(b1, a2) * b1;  b2 = b2 / |b2|;  b3 = cross(b1, b2);  R = [b1 b2 b3].
#pragma once

#include <cmath>

#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

namespace upe {

// Quaternion -> rotation matrix (glm::mat3 is column-major: m[col][row]).
[[nodiscard]] inline glm::mat3 quat_to_matrix(const glm::quat& q) {
  const float w = q.w, x = q.x, y = q.y, z = q.z;
  glm::mat3 m;
  m[0][0] = 1.0f - 2.0f * (y * y + z * z);
  m[0][1] = 2.0f * (x * y + w * z);
  m[0][2] = 2.0f * (x * z - w * y);
  m[1][0] = 2.0f * (x * y - w * z);
  m[1][1] = 1.0f - 2.0f * (x * x + z * z);
  m[1][2] = 2.0f * (y * z + w * x);
  m[2][0] = 2.0f * (x * z + w * y);
  m[2][1] = 2.0f * (y * z - w * x);
  m[2][2] = 1.0f - 2.0f * (x * x + y * y);
  return m;
}

// Rotation matrix -> unit quaternion with w >= 0 (Shepperd's method: picks the
// largest diagonal term so the square root never sees a near-zero argument).
[[nodiscard]] inline glm::quat matrix_to_quat(const glm::mat3& m) {
  const float m00 = m[0][0], m11 = m[1][1], m22 = m[2][2];
  const float trace = m00 + m11 + m22;
  glm::quat q;
  if (trace > 0.0f) {
    const float s = std::sqrt(trace + 1.0f) * 2.0f;
    q.w = 0.25f * s;
    q.x = (m[1][2] - m[2][1]) / s;
    q.y = (m[2][0] - m[0][2]) / s;
    q.z = (m[0][1] - m[1][0]) / s;
  } else if (m00 > m11 && m00 > m22) {
    const float s = std::sqrt(1.0f + m00 - m11 - m22) * 2.0f;
    q.w = (m[1][2] - m[2][1]) / s;
    q.x = 0.25f * s;
    q.y = (m[1][0] + m[0][1]) / s;
    q.z = (m[2][0] + m[0][2]) / s;
  } else if (m11 > m22) {
    const float s = std::sqrt(1.0f + m11 - m00 - m22) * 2.0f;
    q.w = (m[2][0] - m[0][2]) / s;
    q.x = (m[1][0] + m[0][1]) / s;
    q.y = 0.25f * s;
    q.z = (m[2][1] + m[1][2]) / s;
  } else {
    const float s = std::sqrt(1.0f + m22 - m00 - m11) * 2.0f;
    q.w = (m[0][1] - m[1][0]) / s;
    q.x = (m[2][0] + m[0][2]) / s;
    q.y = (m[2][1] + m[1][2]) / s;
    q.z = 0.25f * s;
  }
  if (q.w < 0.0f) q = -q;
  return glm::normalize(q);
}

// Matrix -> 6D: the first two columns, column 0 first.
inline void matrix_to_6d(const glm::mat3& m, float out6[6]) {
  out6[0] = m[0][0];
  out6[1] = m[0][1];
  out6[2] = m[0][2];
  out6[3] = m[1][0];
  out6[4] = m[1][1];
  out6[5] = m[1][2];
}

// 6D -> matrix by Gram-Schmidt (order documented at the top of this file).
// Degenerate input (a zero or parallel column) yields the identity, so a bad
// network output can never produce NaN downstream.
[[nodiscard]] inline glm::mat3 matrix_from_6d(const float r6[6]) {
  const glm::vec3 a1(r6[0], r6[1], r6[2]);
  const glm::vec3 a2(r6[3], r6[4], r6[5]);
  const float n1 = std::sqrt(glm::dot(a1, a1));
  if (!(n1 > 1e-12f) || !std::isfinite(n1)) return glm::mat3(1.0f);
  const glm::vec3 b1 = a1 / n1;
  glm::vec3 b2 = a2 - glm::dot(b1, a2) * b1;
  const float n2 = std::sqrt(glm::dot(b2, b2));
  if (!(n2 > 1e-12f) || !std::isfinite(n2)) return glm::mat3(1.0f);
  b2 = b2 / n2;
  const glm::vec3 b3 = glm::cross(b1, b2);
  return glm::mat3(b1, b2, b3);
}

[[nodiscard]] inline glm::quat quat_from_6d(const float r6[6]) { return matrix_to_quat(matrix_from_6d(r6)); }

inline void quat_to_6d(const glm::quat& q, float out6[6]) { matrix_to_6d(quat_to_matrix(q), out6); }

// Rotation of `angle_rad` about a unit axis.
[[nodiscard]] inline glm::quat quat_from_axis_angle(const glm::vec3& unit_axis, float angle_rad) {
  const float h = 0.5f * angle_rad;
  const float s = std::sin(h);
  return glm::quat(std::cos(h), unit_axis.x * s, unit_axis.y * s, unit_axis.z * s);
}

[[nodiscard]] inline bool is_finite(const glm::vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}
[[nodiscard]] inline bool is_finite(const glm::quat& q) {
  return std::isfinite(q.w) && std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z);
}

}  // namespace upe
