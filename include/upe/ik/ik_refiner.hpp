// Gradient IK refiner: pulls forward kinematics onto target world joint
// positions (per-joint weights) by damped Gauss-Newton (Levenberg-Marquardt)
// steps, each solved exactly in O(joints) over the tree; optional joint limits
// (cone, euler_xyz) by projection; warm-started from the rotations it is given.
// ik_gradient() gives the gradient with respect to local rotations.
//
// An IkRefiner is immutable after create() and may be shared; per-call memory
// is in an IkContext. run() neither allocates nor throws.
// Objective, step, limits, several roots: docs/RUNTIME.md, "ik/ik_refiner.hpp".
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "upe/rotation.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

struct IkJointLimit {
  enum class Type : std::uint8_t { none, cone, euler_xyz };
  Type type = Type::none;
  float max_angle = 3.14159265f;      // cone: radians
  glm::vec3 euler_min{-3.14159265f};  // euler_xyz: radians per axis
  glm::vec3 euler_max{3.14159265f};

  [[nodiscard]] static IkJointLimit cone(float max_angle_rad) {
    IkJointLimit l;
    l.type = Type::cone;
    l.max_angle = max_angle_rad;
    return l;
  }
  [[nodiscard]] static IkJointLimit euler(const glm::vec3& min_rad, const glm::vec3& max_rad) {
    IkJointLimit l;
    l.type = Type::euler_xyz;
    l.euler_min = min_rad;
    l.euler_max = max_rad;
    return l;
  }
};

struct IkSettings {
  int max_iterations = 8;               // LM steps (accepted or rejected)
  float tolerance = 1e-4f;              // metres: stop when every targeted joint is this close
  float min_relative_decrease = 1e-4f;  // stop when a step improves E by less than this fraction
  float initial_damping = 1e-3f;        // lambda at the first step (relative, Marquardt-scaled)
  bool solve_root_translation = false;  // also move joint 0's translation (else it stays as given)
};

// The refiner settings for per-frame retargeting, where the targets are a
// network's joint predictions (g): they are not exactly reachable with the
// target's bone lengths, so the error has a floor (about 1 cm RMS with the
// shipped modules) that Gauss-Newton reaches in two steps; the third step
// changed the RMS by 0.001 mm on the CMU walk -> m21 while costing a third of
// the refiner's time. Stop once a step gains less than 1 %.
[[nodiscard]] inline IkSettings retarget_ik_settings() {
  IkSettings s;
  s.min_relative_decrease = 1e-2f;
  return s;
}

struct IkResult {
  int iterations = 0;              // steps taken (accepted + rejected)
  float initial_max_error = 0.0f;  // metres, over targeted joints
  float max_error = 0.0f;          // metres, over targeted joints, after the solve
  float rms_error = 0.0f;          // metres, weighted-joint RMS (unweighted over targeted joints)
  bool converged = false;          // max_error <= tolerance
};

// XYZ Euler helpers (R = Rx(e.x) * Ry(e.y) * Rz(e.z)), exposed for tests and tools.
[[nodiscard]] inline glm::quat quat_from_euler_xyz(const glm::vec3& e) {
  return quat_from_axis_angle({1, 0, 0}, e.x) * quat_from_axis_angle({0, 1, 0}, e.y) *
         quat_from_axis_angle({0, 0, 1}, e.z);
}
[[nodiscard]] inline glm::vec3 euler_xyz_from_quat(const glm::quat& q) {
  const glm::mat3 m = quat_to_matrix(q);  // m[col][row]
  const float s = m[2][0];                // r02 = sin(y)
  if (s > 0.99999f) return {std::atan2(m[1][2], m[1][1]), 1.57079633f, 0.0f};
  if (s < -0.99999f) return {std::atan2(m[1][2], m[1][1]), -1.57079633f, 0.0f};
  return {std::atan2(-m[2][1], m[2][2]), std::asin(s), std::atan2(-m[1][0], m[0][0])};
}

// exp of a rotation vector (axis * angle) as a unit quaternion.
[[nodiscard]] inline glm::quat quat_exp(const glm::vec3& v) {
  const float a2 = v.x * v.x + v.y * v.y + v.z * v.z;
  if (a2 < 1e-12f) return glm::normalize(glm::quat(1.0f, 0.5f * v.x, 0.5f * v.y, 0.5f * v.z));
  const float a = std::sqrt(a2);
  const float s = std::sin(0.5f * a) / a;
  return glm::quat(std::cos(0.5f * a), v.x * s, v.y * s, v.z * s);
}

// Rotation angle of a unit quaternion, in [0, pi].
[[nodiscard]] inline float quat_angle(const glm::quat& q) {
  const float w = std::fabs(q.w) > 1.0f ? 1.0f : std::fabs(q.w);
  return 2.0f * std::acos(w);
}

// Applies one limit to a local rotation (rest = the joint's rest rotation).
[[nodiscard]] inline glm::quat apply_joint_limit(const IkJointLimit& limit, const glm::quat& rest,
                                                 const glm::quat& local) {
  if (limit.type == IkJointLimit::Type::none) return local;
  glm::quat d = glm::conjugate(rest) * local;
  if (d.w < 0.0f) d = -d;
  if (limit.type == IkJointLimit::Type::cone) {
    const float angle = quat_angle(d);
    if (angle <= limit.max_angle) return local;
    const glm::vec3 v(d.x, d.y, d.z);
    const float n = std::sqrt(glm::dot(v, v));
    if (!(n > 1e-12f)) return local;
    return glm::normalize(rest * quat_from_axis_angle(v / n, limit.max_angle < 0.0f ? 0.0f : limit.max_angle));
  }
  glm::vec3 e = euler_xyz_from_quat(d);
  const glm::vec3 c = glm::clamp(e, limit.euler_min, limit.euler_max);
  if (c == e) return local;
  return glm::normalize(rest * quat_from_euler_xyz(c));
}

class IkContext;

class IkRefiner {
 public:
  // weights: empty (every joint weight 1) or joint_count values >= 0 (0: no
  // target for that joint). limits: empty (none) or joint_count entries.
  // out_of_memory when an allocation fails (no exception escapes).
  [[nodiscard]] static Status create(const Skeleton& skeleton, const IkSettings& settings, Span<const float> weights,
                                     Span<const IkJointLimit> limits, IkRefiner& out) {
    return detail::catch_allocation_failure(
        "IkRefiner::create", [&]() -> Status { return create_unguarded(skeleton, settings, weights, limits, out); });
  }

  [[nodiscard]] int joint_count() const { return static_cast<int>(parents_.size()); }
  [[nodiscard]] const IkSettings& settings() const { return settings_; }

  // targets: joint_count world positions (only joints with weight > 0 are
  // read, they must be finite). local_rotations: joint_count, in: the warm
  // start, out: the solution. root_translation: joint 0's translation, in/out
  // (changed only with settings.solve_root_translation). result: optional.
  [[nodiscard]] inline Status run(IkContext& ctx, Span<const glm::vec3> targets, Span<glm::quat> local_rotations,
                                  glm::vec3& root_translation, IkResult* result = nullptr) const;

  // Gradient of E with respect to local axis-angle increments (L_j -> L_j
  // exp(omega_j)), joint_count entries, and with respect to the root
  // translation. Writes E to *energy when non-null. No allocation.
  [[nodiscard]] inline Status gradient(IkContext& ctx, Span<const glm::vec3> targets,
                                       Span<const glm::quat> local_rotations, const glm::vec3& root_translation,
                                       Span<glm::vec3> grad_local, glm::vec3* grad_root = nullptr,
                                       float* energy = nullptr) const;

 private:
  friend class IkContext;

  [[nodiscard]] static Status create_unguarded(const Skeleton& skeleton, const IkSettings& settings,
                                               Span<const float> weights, Span<const IkJointLimit> limits,
                                               IkRefiner& out) {
    UPE_TRY(validate_skeleton(skeleton));
    const std::size_t n = static_cast<std::size_t>(skeleton.joint_count());
    if (!weights.empty() && weights.size() != n)
      return Status::error(ErrorCode::size_mismatch, "IkRefiner: %zu weights for %zu joints", weights.size(), n);
    if (!limits.empty() && limits.size() != n)
      return Status::error(ErrorCode::size_mismatch, "IkRefiner: %zu joint limits for %zu joints", limits.size(), n);
    if (settings.max_iterations < 0 || settings.max_iterations > 1000)
      return Status::error(ErrorCode::invalid_argument, "IkRefiner: max_iterations %d is not in 0..1000",
                           settings.max_iterations);
    if (!(settings.tolerance >= 0.0f) || !std::isfinite(settings.tolerance) ||
        !(settings.min_relative_decrease >= 0.0f) || !(settings.initial_damping > 0.0f) ||
        !std::isfinite(settings.initial_damping))
      return Status::error(ErrorCode::invalid_argument,
                           "IkRefiner: tolerance and min_relative_decrease must be >= 0, initial_damping > 0");
    IkRefiner r;
    r.settings_ = settings;
    r.parents_ = skeleton.parents;
    r.rest_t_ = skeleton.rest_translations;
    r.rest_q_ = skeleton.rest_rotations;
    r.w2_.assign(n, 1.0f);
    r.has_children_.assign(n, 0);
    for (std::size_t j = 1; j < n; ++j)  // roots after joint 0 (parent -1) are nobody's child
      if (r.parents_[j] >= 0) r.has_children_[static_cast<std::size_t>(r.parents_[j])] = 1;
    for (std::size_t j = 0; j < n; ++j) {
      if (!weights.empty()) {
        const float w = weights[j];
        if (!(w >= 0.0f) || !std::isfinite(w))
          return Status::error(ErrorCode::invalid_argument, "IkRefiner: weight of joint %zu ('%s') is %g, must be >= 0",
                               j, skeleton.names[j].c_str(), static_cast<double>(w));
        r.w2_[j] = w * w;
      }
    }
    r.limits_.assign(n, IkJointLimit());
    for (std::size_t j = 0; j < limits.size(); ++j) {
      const IkJointLimit& l = limits[j];
      const bool ok =
          l.type == IkJointLimit::Type::none ||
          (l.type == IkJointLimit::Type::cone && l.max_angle >= 0.0f && std::isfinite(l.max_angle)) ||
          (l.type == IkJointLimit::Type::euler_xyz && is_finite(l.euler_min) && is_finite(l.euler_max) &&
           l.euler_min.x <= l.euler_max.x && l.euler_min.y <= l.euler_max.y && l.euler_min.z <= l.euler_max.z);
      if (!ok)
        return Status::error(ErrorCode::invalid_argument, "IkRefiner: joint limit of joint %zu ('%s') is invalid", j,
                             skeleton.names[j].c_str());
      r.limits_[j] = l;
      if (l.type != IkJointLimit::Type::none) r.any_limit_ = true;
    }
    r.targeted_ = 0;
    for (float w2 : r.w2_)
      if (w2 > 0.0f) ++r.targeted_;
    out = std::move(r);
    return Status::ok();
  }

  inline void fk(const glm::quat* local, const glm::vec3& root, glm::quat* world, glm::vec3* pos) const;
  [[nodiscard]] inline float energy(const glm::vec3* pos, const glm::vec3* targets, float* max_err,
                                    float* sum_sq) const;
  inline void project_limits(glm::quat* local) const;
  inline void solve_step(IkContext& ctx, const glm::vec3* targets, const glm::vec3* pos, float lambda, glm::vec3* delta,
                         glm::vec3& du_root) const;

  IkSettings settings_;
  std::vector<int> parents_;
  std::vector<glm::vec3> rest_t_;
  std::vector<glm::quat> rest_q_;
  std::vector<float> w2_;
  std::vector<unsigned char> has_children_;
  std::vector<IkJointLimit> limits_;
  int targeted_ = 0;
  bool any_limit_ = false;
};

// Scratch for one character: two FK states (current and candidate) and the
// 3x3 blocks of the Gauss-Newton elimination.
class IkContext {
 public:
  // out_of_memory when an allocation fails (no exception escapes).
  [[nodiscard]] static Status create(const IkRefiner& refiner, IkContext& out) {
    return detail::catch_allocation_failure("IkContext::create",
                                            [&]() -> Status { return create_unguarded(refiner, out); });
  }
  [[nodiscard]] std::size_t joint_count() const { return n_; }

 private:
  friend class IkRefiner;
  [[nodiscard]] static Status create_unguarded(const IkRefiner& refiner, IkContext& out) {
    const std::size_t n = static_cast<std::size_t>(refiner.joint_count());
    if (n == 0) return Status::error(ErrorCode::invalid_argument, "IkContext: the refiner is empty (not created)");
    IkContext c;
    c.n_ = n;
    for (int s = 0; s < 2; ++s) {
      c.local_[s].resize(n);
      c.world_[s].resize(n);
      c.pos_[s].resize(n);
    }
    c.delta_f_.resize(n);
    c.delta_.resize(n);
    c.u_.resize(n);
    c.bone_.resize(n);
    c.sum_e_.resize(n);
    c.sum_pe_.resize(n);
    c.acc_a_.resize(n);
    c.acc_b_.resize(n);
    c.acc_c_.resize(n);
    c.acc_av_.resize(n);
    c.acc_bv_.resize(n);
    c.cinv_.resize(n);
    out = std::move(c);
    return Status::ok();
  }
  std::size_t n_ = 0;
  std::vector<glm::quat> local_[2], world_[2];
  std::vector<glm::vec3> pos_[2];
  std::vector<glm::vec3> delta_f_;
  // Per joint, double: A = sum M_c, B = sum M_c J_c, C = sum J_c^T M_c J_c,
  // a = sum m_c, b = sum J_c^T m_c over the children c; C^-1; the bone to the
  // parent; the step's displacement u and rotation increment delta.
  std::vector<glm::dmat3> acc_a_, acc_b_, acc_c_, cinv_;
  std::vector<glm::dvec3> acc_av_, acc_bv_, bone_, u_, delta_;
  // gradient(): subtree sums (float).
  std::vector<glm::vec3> sum_e_, sum_pe_;
};

// ---------------------------------------------------------------------------- implementation

namespace detail {
// [v]x, the matrix of v x (.): columns v x e_x, v x e_y, v x e_z.
template <class T>
[[nodiscard]] inline glm::mat<3, 3, T> skew(const glm::vec<3, T>& v) {
  using V = glm::vec<3, T>;
  return glm::mat<3, 3, T>(V(T(0), v.z, -v.y), V(-v.z, T(0), v.x), V(v.y, -v.x, T(0)));
}
// Inverse of a symmetric positive definite 3x3 matrix; false if singular.
template <class T>
[[nodiscard]] inline bool inverse_spd3(const glm::mat<3, 3, T>& m, glm::mat<3, 3, T>& out) {
  using V = glm::vec<3, T>;
  const T a = m[0][0], b = m[1][0], c = m[2][0], d = m[1][1], e = m[2][1], f = m[2][2];
  const T c00 = d * f - e * e, c01 = c * e - b * f, c02 = b * e - c * d;
  const T det = a * c00 + b * c01 + c * c02;
  if (!(det > T(0)) || !std::isfinite(det)) return false;
  const T inv = T(1) / det;
  const T c11 = a * f - c * c, c12 = b * c - a * e, c22 = a * d - b * b;
  out = glm::mat<3, 3, T>(V(c00, c01, c02) * inv, V(c01, c11, c12) * inv, V(c02, c12, c22) * inv);
  return true;
}
}  // namespace detail

inline void IkRefiner::fk(const glm::quat* local, const glm::vec3& root, glm::quat* world, glm::vec3* pos) const {
  const std::size_t n = parents_.size();
  world[0] = local[0];
  pos[0] = root;
  for (std::size_t j = 1; j < n; ++j) {
    const int p = parents_[j];
    if (p < 0) {
      world[j] = local[j];
      pos[j] = rest_t_[j];
    } else {
      const std::size_t pp = static_cast<std::size_t>(p);
      world[j] = world[pp] * local[j];
      pos[j] = pos[pp] + world[pp] * rest_t_[j];
    }
  }
}

inline float IkRefiner::energy(const glm::vec3* pos, const glm::vec3* targets, float* max_err, float* sum_sq) const {
  float e = 0.0f, mx = 0.0f, ss = 0.0f;
  for (std::size_t j = 0; j < parents_.size(); ++j) {
    if (w2_[j] == 0.0f) continue;
    const glm::vec3 d = pos[j] - targets[j];
    const float d2 = glm::dot(d, d);
    e += w2_[j] * d2;
    ss += d2;
    if (d2 > mx) mx = d2;
  }
  if (max_err != nullptr) *max_err = std::sqrt(mx);
  if (sum_sq != nullptr) *sum_sq = ss;
  return 0.5f * e;
}

inline void IkRefiner::project_limits(glm::quat* local) const {
  if (!any_limit_) return;
  for (std::size_t j = 0; j < parents_.size(); ++j) local[j] = apply_joint_limit(limits_[j], rest_q_[j], local[j]);
}

// The exact damped Gauss-Newton step on the tree (see the header comment).
inline void IkRefiner::solve_step(IkContext& ctx, const glm::vec3* targets, const glm::vec3* pos, float lambda_f,
                                  glm::vec3* delta_out, glm::vec3& du_root) const {
  // Double precision: the 3x3 blocks of joints with one child are rank 2 (the
  // twist about the bone moves nothing) and only the small damping makes them
  // invertible; float loses the Gauss-Newton step in that cancellation.
  const std::size_t n = parents_.size();
  const double lambda = static_cast<double>(lambda_f);
  glm::dmat3* A = ctx.acc_a_.data();
  glm::dmat3* B = ctx.acc_b_.data();
  glm::dmat3* C = ctx.acc_c_.data();
  glm::dmat3* Ci = ctx.cinv_.data();
  glm::dvec3* av = ctx.acc_av_.data();
  glm::dvec3* bv = ctx.acc_bv_.data();
  glm::dvec3* bone = ctx.bone_.data();
  const glm::dmat3 zero(0.0);
  for (std::size_t j = 0; j < n; ++j) {
    A[j] = zero;
    B[j] = zero;
    C[j] = zero;
    av[j] = glm::dvec3(0.0);
    bv[j] = glm::dvec3(0.0);
  }
  // Backward: eliminate delta_j of every joint with children into the
  // quadratic V_j(u) = u^T M u + 2 m^T u of its own displacement u.
  glm::dmat3 M0(0.0);
  glm::dvec3 m0(0.0);
  for (std::size_t j = n; j-- > 0;) {
    glm::dmat3 M = A[j];
    glm::dvec3 m = av[j];
    if (has_children_[j]) {
      glm::dmat3 c = C[j];
      const double s = (c[0][0] + c[1][1] + c[2][2]) * (1.0 / 3.0);
      glm::dmat3 cinv(0.0);
      if (s > 1e-30) {
        const double damp = (lambda + 1e-12) * s;
        c[0][0] += damp;
        c[1][1] += damp;
        c[2][2] += damp;
        if (!detail::inverse_spd3(c, cinv)) cinv = zero;
      }
      Ci[j] = cinv;
      const glm::dmat3 bc = B[j] * cinv;
      M -= bc * glm::transpose(B[j]);
      m -= bc * bv[j];
    }
    const double w2 = static_cast<double>(w2_[j]);
    if (w2 > 0.0) {
      M[0][0] += w2;
      M[1][1] += w2;
      M[2][2] += w2;
      m += w2 * (glm::dvec3(pos[j]) - glm::dvec3(targets[j]));
    }
    const int p = parents_[j];
    if (p < 0) {
      if (j == 0) {
        M0 = M;
        m0 = m;
      }
      continue;
    }
    const std::size_t pp = static_cast<std::size_t>(p);
    // J = -[bone]x, so that u_j = u_p + J delta_p = u_p + delta_p x bone.
    bone[j] = glm::dvec3(pos[j]) - glm::dvec3(pos[pp]);
    const glm::dmat3 J = -detail::skew(bone[j]);
    const glm::dmat3 MJ = M * J;
    const glm::dmat3 Jt = glm::transpose(J);
    A[pp] += M;
    B[pp] += MJ;
    C[pp] += Jt * MJ;
    av[pp] += m;
    bv[pp] += Jt * m;
  }
  // Root displacement: 0, or the minimiser of V_0 when the root translation is solved.
  glm::dvec3* u = ctx.u_.data();
  glm::dvec3* delta = ctx.delta_.data();
  glm::dvec3 du0(0.0);
  if (settings_.solve_root_translation) {
    glm::dmat3 mi;
    glm::dmat3 Md = M0;
    const double s = (Md[0][0] + Md[1][1] + Md[2][2]) * (1.0 / 3.0);
    Md[0][0] += lambda * s;
    Md[1][1] += lambda * s;
    Md[2][2] += lambda * s;
    if (s > 1e-30 && detail::inverse_spd3(Md, mi)) du0 = -(mi * m0);
  }
  du_root = glm::vec3(du0);
  // Forward: read the increments back in depth-first order.
  for (std::size_t j = 0; j < n; ++j) {
    const int p = parents_[j];
    if (p < 0) {
      u[j] = j == 0 ? du0 : glm::dvec3(0.0);
    } else {
      const std::size_t pp = static_cast<std::size_t>(p);
      u[j] = u[pp] + glm::cross(delta[pp], bone[j]);
    }
    delta[j] = has_children_[j] ? -(Ci[j] * (glm::transpose(B[j]) * u[j] + bv[j])) : glm::dvec3(0.0);
    delta_out[j] = glm::vec3(delta[j]);
  }
}

inline Status IkRefiner::run(IkContext& ctx, Span<const glm::vec3> targets, Span<glm::quat> local_rotations,
                             glm::vec3& root_translation, IkResult* result) const {
  const std::size_t n = parents_.size();
  if (n == 0) return Status::error(ErrorCode::invalid_argument, "IkRefiner::run: the refiner is empty (not created)");
  if (ctx.n_ != n)
    return Status::error(ErrorCode::size_mismatch, "IkRefiner::run: context is for %zu joints, the refiner has %zu",
                         ctx.n_, n);
  if (targets.size() != n || local_rotations.size() != n)
    return Status::error(ErrorCode::size_mismatch, "IkRefiner::run: %zu targets and %zu rotations for %zu joints",
                         targets.size(), local_rotations.size(), n);
  for (std::size_t j = 0; j < n; ++j)
    if (w2_[j] > 0.0f && !is_finite(targets[j]))
      return Status::error(ErrorCode::non_finite, "IkRefiner::run: target of joint %zu is not finite", j);
  if (!is_finite(root_translation))
    return Status::error(ErrorCode::non_finite, "IkRefiner::run: root translation is not finite");
  int cur = 0;
  glm::quat* L = ctx.local_[0].data();
  for (std::size_t j = 0; j < n; ++j) {
    const glm::quat& q = local_rotations[j];
    const float len2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    if (!(len2 > 1e-12f) || !std::isfinite(len2))
      return Status::error(ErrorCode::non_finite, "IkRefiner::run: initial rotation of joint %zu is zero or non-finite",
                           j);
    L[j] = q * (1.0f / std::sqrt(len2));
  }
  project_limits(L);
  glm::vec3 root[2] = {root_translation, root_translation};
  fk(L, root[0], ctx.world_[0].data(), ctx.pos_[0].data());
  float max_err = 0.0f, sum_sq = 0.0f;
  float e = energy(ctx.pos_[0].data(), targets.data(), &max_err, &sum_sq);
  IkResult r;
  r.initial_max_error = max_err;
  float lambda = settings_.initial_damping;
  glm::vec3* delta = ctx.delta_f_.data();
  for (int it = 0; it < settings_.max_iterations; ++it) {
    if (max_err <= settings_.tolerance || targeted_ == 0) break;
    ++r.iterations;
    const int nxt = 1 - cur;
    const glm::quat* Wc = ctx.world_[cur].data();
    const glm::vec3* Pc = ctx.pos_[cur].data();
    const glm::quat* Lc = ctx.local_[cur].data();
    glm::quat* Ln = ctx.local_[nxt].data();
    glm::quat* Wn = ctx.world_[nxt].data();
    glm::vec3 du_root;
    solve_step(ctx, targets.data(), Pc, lambda, delta, du_root);
    // New world rotations of joints with children; locals follow from them.
    for (std::size_t j = 0; j < n; ++j) {
      const int p = parents_[j];
      const glm::quat parent_new = p < 0 ? glm::quat(1, 0, 0, 0) : Wn[static_cast<std::size_t>(p)];
      if (has_children_[j]) {
        const glm::quat g = glm::normalize(quat_exp(delta[j]) * Wc[j]);
        Ln[j] = glm::normalize(glm::conjugate(parent_new) * g);
      } else {
        Ln[j] = Lc[j];
      }
      if (any_limit_) Ln[j] = apply_joint_limit(limits_[j], rest_q_[j], Ln[j]);
      Wn[j] = p < 0 ? Ln[j] : parent_new * Ln[j];
    }
    root[nxt] = root[cur] + du_root;
    fk(Ln, root[nxt], Wn, ctx.pos_[nxt].data());
    float max_n = 0.0f, ss_n = 0.0f;
    const float en = energy(ctx.pos_[nxt].data(), targets.data(), &max_n, &ss_n);
    if (en < e) {
      const float decrease = (e - en) / (e > 0.0f ? e : 1.0f);
      cur = nxt;
      e = en;
      max_err = max_n;
      sum_sq = ss_n;
      lambda = lambda * 0.2f < 1e-7f ? 1e-7f : lambda * 0.2f;
      if (decrease < settings_.min_relative_decrease) break;
    } else {
      lambda *= 10.0f;
      if (lambda > 1e6f) break;
    }
  }
  const glm::quat* Lf = ctx.local_[cur].data();
  for (std::size_t j = 0; j < n; ++j) local_rotations[j] = Lf[j];
  root_translation = root[cur];
  r.max_error = max_err;
  r.rms_error = targeted_ > 0 ? std::sqrt(sum_sq / static_cast<float>(targeted_)) : 0.0f;
  r.converged = max_err <= settings_.tolerance;
  if (result != nullptr) *result = r;
  return Status::ok();
}

inline Status IkRefiner::gradient(IkContext& ctx, Span<const glm::vec3> targets, Span<const glm::quat> local_rotations,
                                  const glm::vec3& root_translation, Span<glm::vec3> grad_local, glm::vec3* grad_root,
                                  float* energy_out) const {
  const std::size_t n = parents_.size();
  if (n == 0 || ctx.n_ != n || targets.size() != n || local_rotations.size() != n || grad_local.size() != n)
    return Status::error(ErrorCode::size_mismatch, "IkRefiner::gradient: spans or context do not match %zu joints", n);
  glm::quat* L = ctx.local_[0].data();
  glm::quat* W = ctx.world_[0].data();
  glm::vec3* P = ctx.pos_[0].data();
  for (std::size_t j = 0; j < n; ++j) {
    if (!is_finite(local_rotations[j]) || (w2_[j] > 0.0f && !is_finite(targets[j])))
      return Status::error(ErrorCode::non_finite, "IkRefiner::gradient: joint %zu has a non-finite input", j);
    L[j] = glm::normalize(local_rotations[j]);
  }
  fk(L, root_translation, W, P);
  // Backward accumulation over subtrees: S_e = sum w^2 e_k, S_pe = sum w^2 p_k x e_k.
  glm::vec3* se = ctx.sum_e_.data();
  glm::vec3* spe = ctx.sum_pe_.data();
  for (std::size_t j = 0; j < n; ++j) se[j] = spe[j] = glm::vec3(0.0f);
  float e = 0.0f;
  for (std::size_t jj = n; jj-- > 0;) {
    const std::size_t j = jj;
    if (w2_[j] > 0.0f) {
      const glm::vec3 err = P[j] - targets[j];
      e += w2_[j] * glm::dot(err, err);
      se[j] += w2_[j] * err;
      spe[j] += w2_[j] * glm::cross(P[j], err);
    }
    // World-frame gradient: sum over the subtree of w^2 (p_k - p_j) x e_k.
    const glm::vec3 gw = spe[j] - glm::cross(P[j], se[j]);
    grad_local[j] = glm::conjugate(W[j]) * gw;
    const int p = parents_[j];
    if (p >= 0) {
      se[static_cast<std::size_t>(p)] += se[j];
      spe[static_cast<std::size_t>(p)] += spe[j];
    }
  }
  if (grad_root != nullptr) *grad_root = se[0];
  if (energy_out != nullptr) *energy_out = 0.5f * e;
  return Status::ok();
}

// Per-joint weights that put end effectors first: leaves (hands, feet, head
// tips) get `leaf_weight`, every other joint `other_weight`.
[[nodiscard]] inline std::vector<float> end_effector_weights(const Skeleton& s, float leaf_weight,
                                                             float other_weight = 1.0f) {
  std::vector<float> w(s.parents.size(), leaf_weight);
  for (std::size_t j = 0; j < s.parents.size(); ++j)
    if (s.parents[j] >= 0) w[static_cast<std::size_t>(s.parents[j])] = other_weight;
  return w;
}

}  // namespace upe
