// Motion clips read from files (BVH, ASF/AMC), and the coordinate conventions
// the readers share: which axis is up, which way the character faces, and
// which length unit the file uses.
//
// Output convention (see rotation.hpp): metres, right-handed, Y up, the
// character faces +Z, +X is the character's left.
//
// Convention inference works on the rest skeleton in file units: joint
// positions are the sums of the rest offsets (all rest rotations identity, as
// in BVH and in ASF's world-aligned bone frames). The heuristics:
//
//  * Up axis. Start at the root and follow single-child links down to the
//    first joint with two or more children (the pelvis). Its largest child
//    subtree (most joints) is the upper body: spine, arms, head; the others
//    are the legs. Up is the file axis (+-X/Y/Z) closest to
//    centroid(upper body joints) - centroid(other subtrees' joints). Arms in a
//    T-pose are symmetric, so they do not pull the centroid sideways. When
//    there is no branching joint or the vector is ~0, up is +Y.
//  * Facing. Mirror-named joint pairs give the character's left: "Left..." vs
//    "Right..." anywhere in the name (any case), a first letter l/L vs r/R
//    ("LHipJoint"/"RHipJoint", "lThigh"/"rThigh", ASF "lfemur"/"rfemur"), or a
//    "_l"/"_r" (".l", "-l", " l") suffix. A pair counts only when both names
//    exist, so "lowerback" is not taken for a left joint. left = sum over
//    pairs of (left position - right position), projected on the horizontal
//    plane and snapped to the closest file axis; forward = left x up. Without
//    pairs, the toes give forward: for the two lowest leaf joints, the
//    horizontal vector from the closest ancestor that is at least 2% of the
//    body height away horizontally. Without either, forward is the axis that
//    maps to +Z under the up rotation alone (i.e. +Z for a Y-up file).
//  * Units (BVH carries none). height = extent of the rest skeleton along up
//    (end sites included), pelvis = height of the first branching joint above
//    the lowest point. The first unit of metres, centimetres, millimetres,
//    inches and CMU units (1/0.45 inch = 0.056444 m) for which the height is
//    in [1.25, 2.25] m and the pelvis in [0.65, 1.15] m wins. These height
//    windows do not overlap, and the pelvis check rejects skeletons whose
//    height fits a unit only by chance. Otherwise ("normalised") the skeleton
//    is scaled to a height of 1.7 m. Callers can always give the scale.
//
// The axis change is a proper rotation M (a signed permutation, det +1), never
// a mirror: offsets and translations become scale * M * v, rotations become
// M * R * M^T (quaternion qm * q * conj(qm)), so world positions of any pose
// become scale * M * p, exactly.
#pragma once

#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "upe/io/text_lines.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

// A sampled clip for one skeleton, laid out for FkJob with batch = frame_count.
struct Motion {
  int frame_count = 0;
  int joint_count = 0;
  double frame_time = 0.0;  // seconds per frame
  // Full local rotations (they replace the rest rotations), joint-major within
  // a frame: frame f joint j at f * joint_count + j.
  std::vector<glm::quat> local_rotations;
  // One per frame: joint 0's local translation (metres).
  std::vector<glm::vec3> root_translations;
  // Empty unless some non-root joint has translation channels; then
  // frame_count * joint_count entries laid out like local_rotations.
  std::vector<glm::vec3> local_translations;

  [[nodiscard]] Span<const glm::quat> frame_rotations(int f) const {
    return Span<const glm::quat>(local_rotations.data() + static_cast<std::size_t>(f) * joint_count,
                                 static_cast<std::size_t>(joint_count));
  }
};

// A signed coordinate axis, or "work it out from the data".
enum class Axis : int { infer = 0, pos_x, neg_x, pos_y, neg_y, pos_z, neg_z };

[[nodiscard]] inline const char* axis_name(Axis a) {
  switch (a) {
    case Axis::infer:
      return "infer";
    case Axis::pos_x:
      return "+X";
    case Axis::neg_x:
      return "-X";
    case Axis::pos_y:
      return "+Y";
    case Axis::neg_y:
      return "-Y";
    case Axis::pos_z:
      return "+Z";
    case Axis::neg_z:
      return "-Z";
  }
  return "?";
}

namespace convention {

// A skeleton in file units and file axes, in double precision, before any
// conversion. Readers fill it from the file, end sites included.
struct RawSkeleton {
  std::vector<std::string> names;
  std::vector<int> parents;  // depth-first: parents[j] < j, -1 for joint 0
  std::vector<glm::dvec3> offsets;
  std::vector<char> is_end_site;  // 1 for BVH End Site / ASF bone end
};

struct Resolved {
  double scale = 1.0;  // metres per file unit
  const char* unit_name = "metres";
  Axis source_up = Axis::pos_y;
  Axis source_forward = Axis::pos_z;
  glm::dmat3 m{1.0};           // target = m * source (proper rotation)
  glm::dquat qm{1, 0, 0, 0};   // the same rotation as a quaternion
  double source_height = 0.0;  // rest extent along up, file units
};

[[nodiscard]] inline glm::dvec3 axis_vector(Axis a) {
  switch (a) {
    case Axis::pos_x:
      return {1, 0, 0};
    case Axis::neg_x:
      return {-1, 0, 0};
    case Axis::pos_y:
      return {0, 1, 0};
    case Axis::neg_y:
      return {0, -1, 0};
    case Axis::pos_z:
      return {0, 0, 1};
    case Axis::neg_z:
      return {0, 0, -1};
    case Axis::infer:
      break;
  }
  return {0, 0, 0};
}

// The signed axis closest to v (ties resolved x, then y, then z); infer for ~0.
[[nodiscard]] inline Axis snap_to_axis(const glm::dvec3& v) {
  const double ax = std::abs(v.x), ay = std::abs(v.y), az = std::abs(v.z);
  if (!(ax + ay + az > 1e-12)) return Axis::infer;
  if (ax >= ay && ax >= az) return v.x > 0 ? Axis::pos_x : Axis::neg_x;
  if (ay >= az) return v.y > 0 ? Axis::pos_y : Axis::neg_y;
  return v.z > 0 ? Axis::pos_z : Axis::neg_z;
}

[[nodiscard]] inline std::vector<glm::dvec3> rest_positions(const RawSkeleton& s) {
  std::vector<glm::dvec3> p(s.offsets.size());
  for (std::size_t j = 0; j < p.size(); ++j) {
    const int parent = s.parents[j];
    p[j] = parent >= 0 ? p[static_cast<std::size_t>(parent)] + s.offsets[j] : s.offsets[j];
  }
  return p;
}

[[nodiscard]] inline std::vector<int> child_counts(const RawSkeleton& s) {
  std::vector<int> c(s.parents.size(), 0);
  for (const int p : s.parents)
    if (p >= 0) ++c[static_cast<std::size_t>(p)];
  return c;
}

// First joint with >= 2 children reached from the root through single-child
// links; -1 when there is none.
[[nodiscard]] inline int find_pelvis(const RawSkeleton& s) {
  const std::vector<int> children = child_counts(s);
  const int n = static_cast<int>(s.parents.size());
  int j = 0;
  while (j < n) {
    if (children[static_cast<std::size_t>(j)] >= 2) return j;
    if (children[static_cast<std::size_t>(j)] == 0) return -1;
    int next = -1;  // the only child
    for (int k = j + 1; k < n; ++k)
      if (s.parents[static_cast<std::size_t>(k)] == j) {
        next = k;
        break;
      }
    j = next;
    if (j < 0) return -1;
  }
  return -1;
}

[[nodiscard]] inline Axis infer_up(const RawSkeleton& s, const std::vector<glm::dvec3>& pos) {
  const int pelvis = find_pelvis(s);
  if (pelvis < 0) return Axis::pos_y;
  const std::size_t n = s.parents.size();
  // top[j]: the pelvis child whose subtree holds j (-1 outside the pelvis).
  // Depth-first order means one forward pass suffices.
  std::vector<int> top(n, -1);
  std::vector<int> size(n, 0);
  for (std::size_t j = static_cast<std::size_t>(pelvis) + 1; j < n; ++j) {
    const int p = s.parents[j];
    if (p == pelvis)
      top[j] = static_cast<int>(j);
    else if (p >= 0)
      top[j] = top[static_cast<std::size_t>(p)];
    if (top[j] >= 0) ++size[static_cast<std::size_t>(top[j])];
  }
  int upper = -1;
  for (std::size_t j = 0; j < n; ++j)
    if (top[j] == static_cast<int>(j) && (upper < 0 || size[j] > size[static_cast<std::size_t>(upper)]))
      upper = static_cast<int>(j);
  glm::dvec3 sum_upper(0.0), sum_other(0.0);
  int n_upper = 0, n_other = 0;
  for (std::size_t j = 0; j < n; ++j) {
    if (top[j] < 0) continue;
    if (top[j] == upper) {
      sum_upper += pos[j];
      ++n_upper;
    } else {
      sum_other += pos[j];
      ++n_other;
    }
  }
  if (n_upper == 0 || n_other == 0) return Axis::pos_y;
  const Axis a = snap_to_axis(sum_upper / double(n_upper) - sum_other / double(n_other));
  return a == Axis::infer ? Axis::pos_y : a;
}

// Name of the mirror joint under one of the rules in the header comment;
// side +1 = this name is a left one, -1 = right. Empty when no rule applies.
inline void mirror_candidates(std::string_view name, std::string out[3], int side[3]) {
  for (int i = 0; i < 3; ++i) {
    out[i].clear();
    side[i] = 0;
  }
  // Rule 1: "left"/"right" anywhere, the case of each letter kept.
  std::string lower(name);
  for (char& c : lower) c = text::to_lower(c);
  const std::size_t l = lower.find("left");
  const std::size_t r = lower.find("right");
  if (l != std::string::npos || r != std::string::npos) {
    const bool is_left = l != std::string::npos && (r == std::string::npos || l < r);
    const std::size_t at = is_left ? l : r;
    const std::string_view from = name.substr(at, is_left ? 4 : 5);
    const char* to = is_left ? "right" : "left";
    std::string repl(to);
    const bool upper_first = from[0] >= 'A' && from[0] <= 'Z';
    const bool upper_all = upper_first && from.size() > 1 && from[1] >= 'A' && from[1] <= 'Z';
    for (std::size_t i = 0; i < repl.size(); ++i)
      if (upper_all || (i == 0 && upper_first)) repl[i] = static_cast<char>(repl[i] - 'a' + 'A');
    out[0] = std::string(name.substr(0, at)) + repl + std::string(name.substr(at + from.size()));
    side[0] = is_left ? 1 : -1;
  }
  // Rule 2: first letter l/L vs r/R.
  if (name.size() > 1) {
    const char c = name[0];
    const char m = c == 'l' ? 'r' : c == 'L' ? 'R' : c == 'r' ? 'l' : c == 'R' ? 'L' : 0;
    if (m != 0) {
      out[1] = std::string(name);
      out[1][0] = m;
      side[1] = (c == 'l' || c == 'L') ? 1 : -1;
    }
  }
  // Rule 3: a separated one-letter suffix.
  if (name.size() > 2) {
    const char sep = name[name.size() - 2];
    const char c = name.back();
    const char m = c == 'l' ? 'r' : c == 'L' ? 'R' : c == 'r' ? 'l' : c == 'R' ? 'L' : 0;
    if (m != 0 && (sep == '_' || sep == '.' || sep == '-' || sep == ' ')) {
      out[2] = std::string(name);
      out[2].back() = m;
      side[2] = (c == 'l' || c == 'L') ? 1 : -1;
    }
  }
}

[[nodiscard]] inline int find_name(const RawSkeleton& s, std::string_view name) {
  for (std::size_t i = 0; i < s.names.size(); ++i)
    if (s.names[i] == name) return static_cast<int>(i);
  return -1;
}

[[nodiscard]] inline glm::dvec3 horizontal(const glm::dvec3& v, const glm::dvec3& up) {
  return v - glm::dot(v, up) * up;
}

// Sum of (left - right) over mirror-named pairs, horizontal part.
[[nodiscard]] inline glm::dvec3 left_from_names(const RawSkeleton& s, const std::vector<glm::dvec3>& pos,
                                                const glm::dvec3& up) {
  glm::dvec3 left(0.0);
  std::string cand[3];
  int side[3];
  for (std::size_t i = 0; i < s.names.size(); ++i) {
    mirror_candidates(s.names[i], cand, side);
    for (int r = 0; r < 3; ++r) {
      if (side[r] == 0) continue;
      const int k = find_name(s, cand[r]);
      if (k < 0 || k == static_cast<int>(i)) continue;
      left += double(side[r]) * (pos[i] - pos[static_cast<std::size_t>(k)]);
      break;
    }
  }
  return horizontal(left, up);
}

// Forward from the feet: toes point forward (see header comment).
[[nodiscard]] inline glm::dvec3 forward_from_toes(const RawSkeleton& s, const std::vector<glm::dvec3>& pos,
                                                  const glm::dvec3& up, double height) {
  const std::vector<int> children = child_counts(s);
  int lowest[2] = {-1, -1};
  for (std::size_t j = 0; j < s.parents.size(); ++j) {
    if (children[j] != 0) continue;
    const double h = glm::dot(pos[j], up);
    const int jj = static_cast<int>(j);
    if (lowest[0] < 0 || h < glm::dot(pos[static_cast<std::size_t>(lowest[0])], up)) {
      lowest[1] = lowest[0];
      lowest[0] = jj;
    } else if (lowest[1] < 0 || h < glm::dot(pos[static_cast<std::size_t>(lowest[1])], up)) {
      lowest[1] = jj;
    }
  }
  glm::dvec3 fwd(0.0);
  for (const int leaf : lowest) {
    if (leaf < 0) continue;
    const glm::dvec3 tip = pos[static_cast<std::size_t>(leaf)];
    for (int a = s.parents[static_cast<std::size_t>(leaf)]; a >= 0; a = s.parents[static_cast<std::size_t>(a)]) {
      const glm::dvec3 d = horizontal(tip - pos[static_cast<std::size_t>(a)], up);
      if (glm::length(d) >= 0.02 * height) {
        fwd += d;
        break;
      }
    }
  }
  return fwd;
}

// The rotation taking source (left, up, forward) to target (+X, +Y, +Z).
[[nodiscard]] inline glm::dmat3 frame_change(Axis up, Axis forward) {
  const glm::dvec3 u = axis_vector(up), f = axis_vector(forward);
  const glm::dvec3 l = glm::cross(u, f);
  // Rows of m are l, u, f: m * l = +X, m * u = +Y, m * f = +Z. glm is
  // column-major, m[col][row].
  glm::dmat3 m;
  for (int c = 0; c < 3; ++c) {
    m[c][0] = l[c];
    m[c][1] = u[c];
    m[c][2] = f[c];
  }
  return m;
}

[[nodiscard]] inline double extent_along(const std::vector<glm::dvec3>& pos, const glm::dvec3& up, double& lowest) {
  double lo = 0.0, hi = 0.0;
  for (std::size_t j = 0; j < pos.size(); ++j) {
    const double h = glm::dot(pos[j], up);
    if (j == 0 || h < lo) lo = h;
    if (j == 0 || h > hi) hi = h;
  }
  lowest = lo;
  return hi - lo;
}

struct UnitCandidate {
  double metres_per_unit;
  const char* name;
};

// See the header comment for the rule. `pelvis_height` < 0 means unknown.
[[nodiscard]] inline UnitCandidate infer_unit(double height, double pelvis_height) {
  static constexpr UnitCandidate kUnits[] = {
      {1.0, "metres"}, {0.01, "centimetres"}, {0.001, "millimetres"}, {0.0254, "inches"}, {0.0254 / 0.45, "cmu_units"}};
  if (!(height > 1e-9) || !std::isfinite(height)) return {1.0, "metres (degenerate skeleton)"};
  for (const UnitCandidate& u : kUnits) {
    const double h = height * u.metres_per_unit;
    const double p = pelvis_height * u.metres_per_unit;
    if (h < 1.25 || h > 2.25) continue;
    if (pelvis_height >= 0.0 && (p < 0.65 || p > 1.15)) continue;
    return u;
  }
  return {1.7 / height, "normalised"};
}

// Works out (or takes from the caller) up, forward and scale. `explicit_scale`
// > 0 overrides the unit inference; `file_scale` > 0 is a unit the format
// itself states (ASF :units) and is used before inference.
[[nodiscard]] inline Status resolve(const RawSkeleton& s, double explicit_scale, double file_scale,
                                    const char* file_unit_name, Axis up, Axis forward, Resolved& out) {
  if (s.parents.empty()) return Status::error(ErrorCode::bad_skeleton, "skeleton has no joints");
  if (explicit_scale < 0.0 || !std::isfinite(explicit_scale))
    return Status::error(ErrorCode::invalid_argument, "scale must be > 0 (or 0 to infer), got %g", explicit_scale);
  const std::vector<glm::dvec3> pos = rest_positions(s);
  if (up == Axis::infer) up = infer_up(s, pos);
  const glm::dvec3 u = axis_vector(up);
  double lowest = 0.0;
  const double height = extent_along(pos, u, lowest);
  if (forward == Axis::infer) {
    const glm::dvec3 left = left_from_names(s, pos, u);
    if (glm::length(left) > 1e-3 * height) {
      forward = snap_to_axis(glm::cross(axis_vector(snap_to_axis(left)), u));
    } else {
      const glm::dvec3 f = forward_from_toes(s, pos, u, height);
      forward = glm::length(f) > 1e-9 ? snap_to_axis(f) : Axis::infer;
      if (forward != Axis::infer && std::abs(glm::dot(axis_vector(forward), u)) > 0.5) forward = Axis::infer;
    }
    if (forward == Axis::infer) {
      // No cue: keep the file's own horizontal axis that is +Z for Y-up.
      const glm::dvec3 z(0, 0, 1), y(0, 1, 0);
      forward = snap_to_axis(std::abs(glm::dot(u, z)) > 0.5 ? (u.z > 0 ? -y : y) : z);
    }
  }
  if (std::abs(glm::dot(axis_vector(forward), u)) > 0.5)
    return Status::error(ErrorCode::invalid_argument, "up axis %s and forward axis %s are not perpendicular",
                         axis_name(up), axis_name(forward));
  out.source_up = up;
  out.source_forward = forward;
  out.m = frame_change(up, forward);
  out.qm = glm::normalize(glm::quat_cast(out.m));
  out.source_height = height;
  if (explicit_scale > 0.0) {
    out.scale = explicit_scale;
    out.unit_name = "explicit";
  } else if (file_scale > 0.0) {
    out.scale = file_scale;
    out.unit_name = file_unit_name;
  } else {
    const int pelvis = find_pelvis(s);
    const double pelvis_height = pelvis >= 0 ? glm::dot(pos[static_cast<std::size_t>(pelvis)], u) - lowest : -1.0;
    const UnitCandidate unit = infer_unit(height, pelvis_height);
    out.scale = unit.metres_per_unit;
    out.unit_name = unit.name;
  }
  return Status::ok();
}

// Converts a file-space translation / rotation to the output convention.
[[nodiscard]] inline glm::vec3 convert_vector(const Resolved& r, const glm::dvec3& v) {
  return glm::vec3(r.scale * (r.m * v));
}
[[nodiscard]] inline glm::quat convert_rotation(const Resolved& r, const glm::dquat& q) {
  return glm::quat(glm::normalize(r.qm * q * glm::conjugate(r.qm)));
}

}  // namespace convention

// Checks that a motion matches a skeleton and holds finite values.
[[nodiscard]] inline Status validate_motion(const Skeleton& s, const Motion& m) {
  const std::size_t n = static_cast<std::size_t>(s.joint_count());
  if (m.joint_count != s.joint_count())
    return Status::error(ErrorCode::size_mismatch, "motion has %d joints, skeleton %zu", m.joint_count, n);
  if (m.frame_count < 0) return Status::error(ErrorCode::invalid_argument, "negative frame count");
  const std::size_t total = n * static_cast<std::size_t>(m.frame_count);
  if (m.local_rotations.size() != total || m.root_translations.size() != static_cast<std::size_t>(m.frame_count) ||
      (!m.local_translations.empty() && m.local_translations.size() != total))
    return Status::error(ErrorCode::size_mismatch, "motion arrays do not match %d frames x %zu joints", m.frame_count,
                         n);
  for (const glm::quat& q : m.local_rotations)
    if (!is_finite(q)) return Status::error(ErrorCode::non_finite, "motion has a non-finite rotation");
  for (const glm::vec3& t : m.root_translations)
    if (!is_finite(t)) return Status::error(ErrorCode::non_finite, "motion has a non-finite root translation");
  for (const glm::vec3& t : m.local_translations)
    if (!is_finite(t)) return Status::error(ErrorCode::non_finite, "motion has a non-finite translation");
  return Status::ok();
}

}  // namespace upe
