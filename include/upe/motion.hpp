// Motion clips read from files (BVH, ASF/AMC), and the coordinate conventions
// the readers share: which axis is up, which way the character faces, and
// which length unit the file uses.
//
// Output convention (see rotation.hpp): metres, right-handed, Y up.
// The inference rule reads the clip's animated world joints, not its rest
// pose; it is written down in docs/CONVENTIONS.md and implemented identically
// in training/upe_train/conventions.py. Readers parse a file once in its own
// units and axes, sample it (sample_clip), resolve the conventions (resolve)
// and parse again with every value explicit.
#pragma once

#include <algorithm>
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

// World joint positions of a few frames of a clip, in file units and axes,
// End Sites included: what the inference reads (docs/CONVENTIONS.md).
struct Samples {
  int joint_count = 0;
  std::vector<int> frames;            // the frame of each sample; -1 for the rest pose
  std::vector<glm::dvec3> positions;  // sample-major: sample k joint j at k * joint_count + j
  [[nodiscard]] std::size_t count() const { return frames.size(); }
  [[nodiscard]] const glm::dvec3& at(std::size_t k, std::size_t j) const {
    return positions[k * static_cast<std::size_t>(joint_count) + j];
  }
};

struct Resolved {
  double scale = 1.0;  // metres per file unit
  const char* unit_name = "metres";
  Axis source_up = Axis::pos_y;
  Axis source_forward = Axis::pos_z;  // the file axis that became +Z
  glm::dmat3 m{1.0};                  // target = m * source (proper rotation)
  glm::dquat qm{1, 0, 0, 0};          // the same rotation as a quaternion
  double source_height = 0.0;         // lower median over samples of the extent along up, file units
  double standing_height = 0.0;       // upper decile of the same (the unit test), file units
  // What the inference saw, for --verbose and upe-inspect.
  Axis facing = Axis::infer;    // the character's facing at the first sample, file axes; infer = unknown
  const char* facing_cue = "";  // "mirror-named pairs", "toes", "no cue"
  int pelvis = -1;              // the first branching joint, -1 when there is none
  int sample_count = 0;         // frames sampled (1 for the rest pose)
  int up_votes = 0;             // samples that voted for source_up (0 when up was given)
  int votes = 0;                // samples that voted at all
  double pelvis_height = -1.0;  // upper decile of the pelvis above the lowest joint, file units
  bool up_given = false, forward_given = false;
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

// The frames the inference samples: 0, s, 2s, ... < F with s = ceil(F / 64).
[[nodiscard]] inline std::vector<int> sample_frames(int frame_count) {
  std::vector<int> frames;
  if (frame_count <= 0) return frames;
  const int step = (frame_count + 63) / 64;
  for (int f = 0; f < frame_count; f += step) frames.push_back(f);
  return frames;
}

// World positions of the sampled frames (or the rest pose for a clip with no
// frames) of a clip read in file units and axes: one FK pass per sample, in
// double precision. Motion rotations are full local rotations; a joint's
// translation is its per-frame local translation when the clip has them, the
// root's track for joint 0, otherwise its rest translation.
[[nodiscard]] inline Status sample_clip(const Skeleton& s, const Motion& m, Samples& out) {
  out = Samples{};
  const std::size_t n = s.parents.size();
  if (n == 0) return Status::error(ErrorCode::bad_skeleton, "skeleton has no joints");
  out.joint_count = static_cast<int>(n);
  out.frames = sample_frames(m.frame_count);
  const bool rest = out.frames.empty();
  if (rest) out.frames.push_back(-1);
  out.positions.resize(out.frames.size() * n);
  std::vector<glm::dquat> world(n);
  for (std::size_t k = 0; k < out.frames.size(); ++k) {
    const int f = out.frames[k];
    const std::size_t base = rest ? 0 : static_cast<std::size_t>(f) * n;
    glm::dvec3* pos = out.positions.data() + k * n;
    for (std::size_t j = 0; j < n; ++j) {
      const glm::dquat r = rest ? glm::dquat(s.rest_rotations[j]) : glm::dquat(m.local_rotations[base + j]);
      glm::dvec3 t = glm::dvec3(s.rest_translations[j]);
      if (!rest && !m.local_translations.empty())
        t = glm::dvec3(m.local_translations[base + j]);
      else if (!rest && j == 0)
        t = glm::dvec3(m.root_translations[static_cast<std::size_t>(f)]);
      const int p = s.parents[j];
      if (p < 0) {
        world[j] = r;
        pos[j] = t;
      } else {
        world[j] = world[static_cast<std::size_t>(p)] * r;
        pos[j] = pos[static_cast<std::size_t>(p)] + world[static_cast<std::size_t>(p)] * t;
      }
      if (!std::isfinite(pos[j].x) || !std::isfinite(pos[j].y) || !std::isfinite(pos[j].z))
        return Status::error(ErrorCode::non_finite, "frame %d: joint '%s' has a non-finite position", f,
                             s.names[j].c_str());
    }
  }
  return Status::ok();
}

[[nodiscard]] inline std::vector<int> child_counts(const std::vector<int>& parents) {
  std::vector<int> c(parents.size(), 0);
  for (const int p : parents)
    if (p >= 0) ++c[static_cast<std::size_t>(p)];
  return c;
}

// First joint with >= 2 children reached from the root through single-child
// links; -1 when there is none.
[[nodiscard]] inline int find_pelvis(const std::vector<int>& parents) {
  const std::vector<int> children = child_counts(parents);
  const int n = static_cast<int>(parents.size());
  int j = 0;
  while (j < n) {
    if (children[static_cast<std::size_t>(j)] >= 2) return j;
    if (children[static_cast<std::size_t>(j)] == 0) return -1;
    int next = -1;  // the only child
    for (int k = j + 1; k < n; ++k)
      if (parents[static_cast<std::size_t>(k)] == j) {
        next = k;
        break;
      }
    j = next;
    if (j < 0) return -1;
  }
  return -1;
}

// Per joint: 1 in the pelvis's largest child subtree (the upper body), 2 in
// its other subtrees, 0 elsewhere (the pelvis and joints above it).
[[nodiscard]] inline std::vector<int> body_parts(const std::vector<int>& parents, int pelvis) {
  const std::size_t n = parents.size();
  std::vector<int> part(n, 0);
  if (pelvis < 0) return part;
  // top[j]: the pelvis child whose subtree holds j (-1 outside the pelvis).
  // Depth-first order means one forward pass suffices.
  std::vector<int> top(n, -1);
  std::vector<int> size(n, 0);
  for (std::size_t j = static_cast<std::size_t>(pelvis) + 1; j < n; ++j) {
    const int p = parents[j];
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
  for (std::size_t j = 0; j < n; ++j)
    if (top[j] >= 0) part[j] = top[j] == upper ? 1 : 2;
  return part;
}

// Name of the mirror joint under one of the rules in docs/CONVENTIONS.md;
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

[[nodiscard]] inline int find_name(const std::vector<std::string>& names, std::string_view name) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

[[nodiscard]] inline glm::dvec3 horizontal(const glm::dvec3& v, const glm::dvec3& up) {
  return v - glm::dot(v, up) * up;
}

// Sum of (left - right) over mirror-named pairs, horizontal part.
[[nodiscard]] inline glm::dvec3 left_from_names(const std::vector<std::string>& names, const glm::dvec3* pos,
                                                const glm::dvec3& up) {
  glm::dvec3 left(0.0);
  std::string cand[3];
  int side[3];
  for (std::size_t i = 0; i < names.size(); ++i) {
    mirror_candidates(names[i], cand, side);
    for (int r = 0; r < 3; ++r) {
      if (side[r] == 0) continue;
      const int k = find_name(names, cand[r]);
      if (k < 0 || k == static_cast<int>(i)) continue;
      left += double(side[r]) * (pos[i] - pos[static_cast<std::size_t>(k)]);
      break;
    }
  }
  return horizontal(left, up);
}

// Forward from the feet: for the two lowest leaves, the horizontal vector from
// the closest ancestor at least 2% of the height away horizontally.
[[nodiscard]] inline glm::dvec3 forward_from_toes(const std::vector<int>& parents, const glm::dvec3* pos,
                                                  const glm::dvec3& up, double height) {
  const std::vector<int> children = child_counts(parents);
  int lowest[2] = {-1, -1};
  for (std::size_t j = 0; j < parents.size(); ++j) {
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
    for (int a = parents[static_cast<std::size_t>(leaf)]; a >= 0; a = parents[static_cast<std::size_t>(a)]) {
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

// The file axis that becomes +Z under the smallest rotation taking `up` to +Y.
[[nodiscard]] inline Axis minimal_forward(Axis up) {
  switch (up) {
    case Axis::pos_z:
      return Axis::neg_y;
    case Axis::neg_z:
      return Axis::pos_y;
    default:
      return Axis::pos_z;
  }
}

// The element at index (n - 1) * num / den of the sorted values (no
// interpolation, so C++ and Python agree exactly): 1/2 is the lower median,
// 9/10 the upper decile.
[[nodiscard]] inline double order_statistic(std::vector<double> v, std::size_t num, std::size_t den) {
  if (v.empty()) return 0.0;
  const std::size_t k = (v.size() - 1) * num / den;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

struct UnitCandidate {
  double metres_per_unit;
  const char* name;
};

// See docs/CONVENTIONS.md: `height` and `pelvis_height` are upper deciles
// over the samples (standing, not crouching); `pelvis_height` < 0 means unknown.
[[nodiscard]] inline UnitCandidate infer_unit(double height, double pelvis_height) {
  static constexpr UnitCandidate kUnits[] = {
      {1.0, "metres"}, {0.01, "centimetres"}, {0.001, "millimetres"}, {0.0254, "inches"}, {0.0254 / 0.45, "cmu_units"}};
  for (const UnitCandidate& u : kUnits) {
    const double h = height * u.metres_per_unit;
    const double p = pelvis_height * u.metres_per_unit;
    if (h < 1.25 || h > 2.6) continue;
    if (pelvis_height >= 0.0 && (p < 0.55 || p > 1.15)) continue;
    return u;
  }
  return {0.0, "normalised"};  // the caller scales the median height to 1.7 m
}

// Up by a vote over the samples (docs/CONVENTIONS.md); errors say why not.
[[nodiscard]] inline Status infer_up(const std::vector<int>& parents, const Samples& samples, int pelvis,
                                     Resolved& out) {
  if (pelvis < 0)
    return Status::error(ErrorCode::bad_skeleton,
                         "cannot infer the up axis: no joint has two or more children (a single chain is not a "
                         "human); give the up axis");
  const std::vector<int> part = body_parts(parents, pelvis);
  static constexpr Axis kOrder[6] = {Axis::pos_x, Axis::neg_x, Axis::pos_y, Axis::neg_y, Axis::pos_z, Axis::neg_z};
  int count[6] = {0, 0, 0, 0, 0, 0};
  int votes = 0;
  for (std::size_t k = 0; k < samples.count(); ++k) {
    glm::dvec3 upper(0.0), other(0.0);
    int nu = 0, no = 0;
    for (std::size_t j = 0; j < part.size(); ++j) {
      if (part[j] == 1) {
        upper += samples.at(k, j);
        ++nu;
      } else if (part[j] == 2) {
        other += samples.at(k, j);
        ++no;
      }
    }
    if (nu == 0 || no == 0) break;
    const Axis a = snap_to_axis(upper / double(nu) - other / double(no));
    if (a == Axis::infer) continue;
    ++votes;
    for (int i = 0; i < 6; ++i)
      if (kOrder[i] == a) ++count[i];
  }
  if (votes == 0)
    return Status::error(ErrorCode::bad_skeleton,
                         "cannot infer the up axis: the upper body and the legs are at the same point in every sampled "
                         "frame; give the up axis");
  int best = 0, second = -1;
  for (int i = 1; i < 6; ++i)
    if (count[i] > count[best]) best = i;
  for (int i = 0; i < 6; ++i)
    if (i != best && (second < 0 || count[i] > count[second])) second = i;
  out.source_up = kOrder[best];
  out.up_votes = count[best];
  out.votes = votes;
  if (10 * count[best] < 6 * votes)
    return Status::error(ErrorCode::bad_skeleton,
                         "up axis ambiguous: %s in %d%% and %s in %d%% of %d sampled frames (the figure is not upright "
                         "in most frames); give the up axis",
                         axis_name(kOrder[best]), 100 * count[best] / votes, axis_name(kOrder[second]),
                         100 * count[second] / votes, votes);
  return Status::ok();
}

// Works out (or takes from the caller) up, the axis change and the scale from
// the samples (docs/CONVENTIONS.md). `explicit_scale` > 0 overrides the unit
// inference; `file_scale` > 0 is a unit the format itself states (ASF :units).
[[nodiscard]] inline Status resolve(const std::vector<std::string>& names, const std::vector<int>& parents,
                                    const Samples& samples, double explicit_scale, double file_scale,
                                    const char* file_unit_name, Axis up, Axis forward, Resolved& out) {
  out = Resolved{};
  const std::size_t n = parents.size();
  if (n == 0) return Status::error(ErrorCode::bad_skeleton, "skeleton has no joints");
  if (samples.count() == 0 || static_cast<std::size_t>(samples.joint_count) != n)
    return Status::error(ErrorCode::size_mismatch, "convention samples do not match the skeleton's %zu joints", n);
  if (explicit_scale < 0.0 || !std::isfinite(explicit_scale))
    return Status::error(ErrorCode::invalid_argument, "scale must be > 0 (or 0 to infer), got %g", explicit_scale);
  out.sample_count = static_cast<int>(samples.count());
  out.pelvis = find_pelvis(parents);
  out.up_given = up != Axis::infer;
  out.forward_given = forward != Axis::infer;
  if (up == Axis::infer) {
    UPE_TRY(infer_up(parents, samples, out.pelvis, out));
    up = out.source_up;
  }
  const glm::dvec3 u = axis_vector(up);

  // Heights over the samples: the median extent (reported; normalised units),
  // upper deciles of the extent and of the pelvis (the unit test: standing).
  std::vector<double> heights, pelvis_heights;
  for (std::size_t k = 0; k < samples.count(); ++k) {
    double lo = 0.0, hi = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const double h = glm::dot(samples.at(k, j), u);
      if (j == 0 || h < lo) lo = h;
      if (j == 0 || h > hi) hi = h;
    }
    heights.push_back(hi - lo);
    if (out.pelvis >= 0)
      pelvis_heights.push_back(glm::dot(samples.at(k, static_cast<std::size_t>(out.pelvis)), u) - lo);
  }
  const double height = order_statistic(heights, 1, 2);
  out.source_height = height;
  out.standing_height = order_statistic(heights, 9, 10);
  out.pelvis_height = out.pelvis >= 0 ? order_statistic(pelvis_heights, 9, 10) : -1.0;
  // Facing at the first sample: reported, never applied.
  const glm::dvec3* first = samples.positions.data();
  const glm::dvec3 left = left_from_names(names, first, u);
  if (height > 0.0 && glm::length(left) > 1e-3 * height) {
    out.facing = snap_to_axis(glm::cross(axis_vector(snap_to_axis(left)), u));
    out.facing_cue = "mirror-named pairs";
  } else {
    const glm::dvec3 f = forward_from_toes(parents, first, u, height);
    const Axis a = glm::length(f) > 1e-9 ? snap_to_axis(f) : Axis::infer;
    if (a != Axis::infer && std::abs(glm::dot(axis_vector(a), u)) < 0.5) {
      out.facing = a;
      out.facing_cue = "toes";
    } else {
      out.facing_cue = "no cue";
    }
  }

  if (forward == Axis::infer) forward = minimal_forward(up);
  if (std::abs(glm::dot(axis_vector(forward), u)) > 0.5)
    return Status::error(ErrorCode::invalid_argument, "up axis %s and forward axis %s are not perpendicular",
                         axis_name(up), axis_name(forward));
  out.source_up = up;
  out.source_forward = forward;
  out.m = frame_change(up, forward);
  out.qm = glm::normalize(glm::quat_cast(out.m));
  if (explicit_scale > 0.0) {
    out.scale = explicit_scale;
    out.unit_name = "explicit";
  } else if (file_scale > 0.0) {
    out.scale = file_scale;
    out.unit_name = file_unit_name;
  } else {
    if (!(height > 1e-9) || !std::isfinite(height))
      return Status::error(ErrorCode::bad_skeleton,
                           "cannot infer the unit: the figure has no height along %s (all joints at one level); give "
                           "the scale",
                           axis_name(up));
    UnitCandidate unit = infer_unit(out.standing_height, out.pelvis_height);
    if (unit.metres_per_unit == 0.0) unit = {1.7 / height, "normalised"};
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
