// Pose normalisation: the C++ re-implementation of training/upe_train/normalise.py
// (its module docstring and MODULE_CONTRACT.md section 0.2 are the definition).
//
// Per frame, for world joints P (metres, Y up), root r, hips l / rr:
//   a     = P[l] - P[rr]
//   theta = atan2(-a.z, a.x)                (0 when a.x^2 + a.z^2 <= 1e-16)
//   Q[j]  = R_y(-theta) (P[j] - P[r])       R_y(a) = [[cos a,0,sin a],[0,1,0],[-sin a,0,cos a]]
// Root motion, kept apart from the pose (never seen by a network):
//   track[t] = (dx, dz, dtheta, h): (dx,_,dz) = R_y(-theta_{t-1}) (P_t[r] - P_{t-1}[r]),
//   dtheta = wrap(theta_t - theta_{t-1}) to (-pi, pi], h = P_t[r].y; frame 0: (0, 0, 0, h)
//   and start = (x_0, z_0, theta_0).
// Computed in double from float inputs, as numpy does (float64).
// Contract: training/MODULE_CONTRACT.md section 0.2
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

// Where the character is: its root's world position and facing yaw (radians
// about +Y; 0 = facing +Z).
struct RootFrame {
  glm::dvec3 root{0.0};
  double theta = 0.0;
};

// One row of the root track (normalise.py): motion in the previous facing frame.
struct RootMotion {
  float dx = 0.0f, dz = 0.0f, dtheta = 0.0f, h = 0.0f;
  // Planted source feet (RetargetContext foot contacts, not part of the
  // contract's track): bit 0 left ankle, 1 right ankle, 2 left toe base,
  // 3 right toe base. 0 when contacts are off or unknown.
  uint32_t contacts = 0;
};

[[nodiscard]] inline double wrap_angle(double a) {
  constexpr double kPi = 3.14159265358979323846;
  const double m = std::fmod(kPi - a, 2.0 * kPi);
  return kPi - (m < 0.0 ? m + 2.0 * kPi : m);  // numpy's mod is a floor mod: [0, 2pi)
}

[[nodiscard]] inline double facing_yaw(const glm::dvec3& left_hip, const glm::dvec3& right_hip) {
  const glm::dvec3 a = left_hip - right_hip;
  return a.x * a.x + a.z * a.z > 1e-16 ? std::atan2(-a.z, a.x) : 0.0;
}

// R_y(angle) v.
[[nodiscard]] inline glm::dvec3 rotate_y(double angle, const glm::dvec3& v) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {c * v.x + s * v.z, v.y, -s * v.x + c * v.z};
}

[[nodiscard]] inline glm::quat quat_y(double angle) {
  return glm::quat(static_cast<float>(std::cos(0.5 * angle)), 0.0f, static_cast<float>(std::sin(0.5 * angle)), 0.0f);
}

// World joints -> normalised pose q_out (joint-major xyz, joints * 3 floats) and the root frame.
[[nodiscard]] inline Status normalise_pose(Span<const glm::vec3> world, int root, int left, int right,
                                           Span<float> q_out, RootFrame& frame) {
  const std::size_t n = world.size();
  if (q_out.size() != 3 * n)
    return Status::error(ErrorCode::size_mismatch, "normalise_pose: %zu joints need %zu floats, got %zu", n, 3 * n,
                         q_out.size());
  if (root < 0 || left < 0 || right < 0 || static_cast<std::size_t>(root) >= n || static_cast<std::size_t>(left) >= n ||
      static_cast<std::size_t>(right) >= n)
    return Status::error(ErrorCode::invalid_argument,
                         "normalise_pose: root %d / hips %d, %d out of range for %zu joints", root, left, right, n);
  for (std::size_t j = 0; j < n; ++j)
    if (!std::isfinite(world[j].x) || !std::isfinite(world[j].y) || !std::isfinite(world[j].z))
      return Status::error(ErrorCode::non_finite, "normalise_pose: joint %zu is not finite", j);
  const glm::dvec3 r(world[static_cast<std::size_t>(root)]);
  const double theta =
      facing_yaw(glm::dvec3(world[static_cast<std::size_t>(left)]), glm::dvec3(world[static_cast<std::size_t>(right)]));
  for (std::size_t j = 0; j < n; ++j) {
    const glm::dvec3 q = rotate_y(-theta, glm::dvec3(world[j]) - r);
    q_out[3 * j + 0] = static_cast<float>(q.x);
    q_out[3 * j + 1] = static_cast<float>(q.y);
    q_out[3 * j + 2] = static_cast<float>(q.z);
  }
  frame.root = r;
  frame.theta = theta;
  return Status::ok();
}

// The track row of frame `cur` after `prev` (first frame: prev == nullptr).
[[nodiscard]] inline RootMotion root_motion(const RootFrame* prev, const RootFrame& cur) {
  RootMotion m;
  m.h = static_cast<float>(cur.root.y);
  if (prev == nullptr) return m;
  const glm::dvec3 d = rotate_y(-prev->theta, cur.root - prev->root);
  m.dx = static_cast<float>(d.x);
  m.dz = static_cast<float>(d.z);
  m.dtheta = static_cast<float>(wrap_angle(cur.theta - prev->theta));
  return m;
}

// Rebuild: the frame after `prev` given a track row (first frame: pass the
// start frame as `prev` with first = true, only h is taken from the row).
[[nodiscard]] inline RootFrame advance_root(const RootFrame& prev, const RootMotion& m, bool first) {
  RootFrame f = prev;
  if (!first) {
    const glm::dvec3 d = rotate_y(prev.theta, glm::dvec3(m.dx, 0.0, m.dz));
    f.root.x = prev.root.x + d.x;
    f.root.z = prev.root.z + d.z;
    f.theta = prev.theta + static_cast<double>(m.dtheta);
  }
  f.root.y = static_cast<double>(m.h);
  return f;
}

// P = root + R_y(theta) Q for one normalised joint.
[[nodiscard]] inline glm::vec3 denormalise_point(const RootFrame& f, const glm::vec3& q) {
  return glm::vec3(f.root + rotate_y(f.theta, glm::dvec3(q)));
}

}  // namespace upe
