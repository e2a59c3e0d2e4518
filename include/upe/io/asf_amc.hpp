// Acclaim ASF (skeleton) + AMC (motion) reader, as used by the CMU motion
// capture database: text -> upe::Skeleton + upe::Motion in the upe convention
// (metres, Y up, facing +Z, +X = character's left). Same guarantees as the BVH
// reader: std + glm + upe only, no exceptions, no recursion, bounds-checked;
// bad input gives ErrorCode::parse_error naming the line ("ASF line N" /
// "AMC line N").
//
// Skeleton layout (the same as the cgspeed BVH conversions of CMU, so an ASF
// and the BVH of the same take line up joint for joint):
//  * joint 0 is "root", at ASF :root position;
//  * every bone b becomes a joint at the START of the bone, i.e. at the end of
//    its parent bone: rest offset = parent.direction * parent.length (zero for
//    children of the root); the joint's rotation turns bone b itself;
//  * a bone without children also gets "<bone>_end" at its tip, offset
//    b.direction * b.length (dropped with keep_end_sites = false), so the tip
//    of every bone is a joint.
//  Rest rotations are identity: frames are aligned with the file's axes.
//
// Rotations. ASF gives each bone an `axis ax ay az ORDER` (its local frame C
// in world-aligned coordinates) and AMC gives per-frame angles for the bone's
// `dof`. Following the Acclaim convention (and the CMU/USC mocapPlayer), the
// rotation listed FIRST is applied FIRST to a vector, so for "XYZ" and
// "dof rx ry rz":
//      C = Rz(az) * Ry(ay) * Rx(ax),     M = Rz(rz) * Ry(ry) * Rx(rx)
// (column vectors; missing dofs are zero). The bone's local rotation is
//      L = C * M * C^-1
// and its world rotation is L(root) * ... * L(parent) * L(b): the C of the
// parent cancels, because every C is expressed in world-aligned axes. The
// root uses :root `orientation` with `axis` as its C and the RX/RY/RZ of
// `order` as its M. The root's TX/TY/TZ are its absolute translation (missing
// ones come from `position`).
//
// Units. Lengths and root translations are in inches divided by `:units
// length` (CMU: length 0.45, so 1 unit = 1/0.45 inch = 0.056444 m), angles
// are `angle deg|rad` (an AMC ":RADIANS"/":DEGREES" line overrides it for the
// AMC values). AsfAmcOptions::scale overrides the length unit. Up and facing
// are inferred from the AMC's animation as for BVH (docs/CONVENTIONS.md) unless given.
// AMC stores no frame rate: frame_time comes from the options (CMU: 120 Hz).
//
// Accepted: '#' comment lines anywhere (the "#!OML:ASF ..." first line of
// CMU AMCs included), unknown ASF sections and unknown bone keys (bodymass,
// cofmass, ...) are skipped, `limits` and its continuation lines are ignored.
// AMC frames must be numbered consecutively; a bone missing from a frame keeps
// zero angles; tx/ty/tz/l dofs on bones are rejected as unsupported.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/io/text_lines.hpp"
#include "upe/motion.hpp"
#include "upe/skeleton.hpp"
#include "upe/status.hpp"

namespace upe {

struct AsfAmcOptions {
  float scale = 0.0f;               // metres per file unit; 0 = 0.0254 / (ASF :units length)
  Axis up = Axis::infer;            // the file's up axis
  Axis forward = Axis::infer;       // the direction the character faces in the file
  bool keep_end_sites = true;       // "<bone>_end" joints at the tips of leaf bones
  double frame_time = 1.0 / 120.0;  // AMC has no rate; CMU captured at 120 Hz
};

enum class AsfDof : std::uint8_t { rx, ry, rz, tx, ty, tz };

struct AsfBone {
  std::string name;
  int line = 0;    // line of its `begin` (ASF)
  int joint = -1;  // its joint in AsfSkeleton::skeleton
  int dof_count = 0;
  AsfDof dofs[6] = {};
  glm::dquat c{1, 0, 0, 0};  // local frame C (file axes)
};

// A parsed ASF: the output skeleton plus what reading an AMC needs.
struct AsfSkeleton {
  Skeleton skeleton;
  std::vector<AsfBone> bones;  // bones[0] is the root
  convention::Resolved conv;
  glm::dvec3 root_position{0.0};  // :root position, file units and axes
  double angle_to_rad = 3.14159265358979323846 / 180.0;
  double length_unit = 1.0;  // ASF :units length
};

struct AsfAmcInfo {
  float scale_applied = 0.0f;
  const char* unit_name = "";
  Axis source_up = Axis::infer;
  Axis source_forward = Axis::infer;
  int bone_count = 0;  // ASF bones, root included
  int frame_count = 0;
};

namespace asf_detail {

constexpr double kPi = 3.14159265358979323846;

[[nodiscard]] inline Status err(const char* file, int line, const char* what) {
  return Status::error(ErrorCode::parse_error, "%s line %d: %s", file, line, what);
}

[[nodiscard]] inline Status err_token(const char* file, int line, const char* what, std::string_view tok) {
  const text::TokenExcerpt t(tok);
  return Status::error(ErrorCode::parse_error, "%s line %d: %s '%s'", file, line, what, t.c_str());
}

[[nodiscard]] inline glm::dvec3 unit_axis(char a) {
  return a == 'X' ? glm::dvec3(1, 0, 0) : a == 'Y' ? glm::dvec3(0, 1, 0) : glm::dvec3(0, 0, 1);
}

// Rotations in "first listed, first applied" order: R = R(order[2]) R(order[1]) R(order[0]).
[[nodiscard]] inline glm::dquat rotation_xyz_order(const char order[3], const double angles_rad[3]) {
  glm::dquat q(1, 0, 0, 0);
  for (int k = 0; k < 3; ++k) {
    const int axis = order[k] - 'X';
    q = glm::angleAxis(angles_rad[axis], unit_axis(order[k])) * q;
  }
  return q;
}

// "XYZ", "zyx", ...: a permutation of X, Y, Z.
[[nodiscard]] inline bool parse_axis_order(std::string_view tok, char out[3]) {
  if (tok.size() != 3) return false;
  bool seen[3] = {};
  for (int k = 0; k < 3; ++k) {
    const char c = static_cast<char>(text::to_lower(tok[static_cast<std::size_t>(k)]) - 'a' + 'A');
    if (c < 'X' || c > 'Z' || seen[c - 'X']) return false;
    seen[c - 'X'] = true;
    out[k] = c;
  }
  return true;
}

[[nodiscard]] inline bool parse_dof(std::string_view tok, AsfDof& out) {
  static constexpr struct {
    const char* name;
    AsfDof dof;
  } kNames[] = {{"rx", AsfDof::rx}, {"ry", AsfDof::ry}, {"rz", AsfDof::rz},
                {"tx", AsfDof::tx}, {"ty", AsfDof::ty}, {"tz", AsfDof::tz}};
  for (const auto& n : kNames)
    if (text::iequals(tok, n.name)) {
      out = n.dof;
      return true;
    }
  return false;
}

// Reads exactly `n` numbers from `rest`.
[[nodiscard]] inline Status numbers(std::string_view& rest, int line, int n, double* out, const char* what) {
  std::string_view tok;
  for (int k = 0; k < n; ++k) {
    if (!text::next_token(rest, tok)) return err("ASF", line, what);
    if (!text::parse_double(tok, out[k])) return err_token("ASF", line, "bad number", tok);
  }
  return Status::ok();
}

struct RawBone {
  std::string name;
  int line = 0;
  bool has_name = false, has_direction = false, has_length = false;
  glm::dvec3 direction{0.0};
  double length = 0.0;
  double axis[3] = {0, 0, 0};
  char axis_order[3] = {'X', 'Y', 'Z'};
  int dof_count = 0;
  AsfDof dofs[6] = {};
  int parent = -1;  // index into the bone list (0 = root), -1 = not yet attached
  std::vector<int> children;
};

struct AsfFile {
  std::vector<RawBone> bones;     // [0] = root
  glm::dvec3 root_position{0.0};  // :root position
  double length_unit = 1.0;
  bool has_length_unit = false;
  double angle_to_rad = kPi / 180.0;
  bool has_hierarchy = false;
};

class AsfParser {
 public:
  explicit AsfParser(std::string_view t) : lines_(t) {}

  [[nodiscard]] Status parse(AsfFile& f) {
    f = AsfFile{};
    f.bones.emplace_back();
    f.bones[0].name = "root";
    f.bones[0].has_name = f.bones[0].has_direction = f.bones[0].has_length = true;
    std::string_view line;
    bool have_line = lines_.next_data(line);
    while (have_line) {
      const std::string_view t = text::trim(line);
      if (t[0] != ':') return err_token("ASF", lines_.line_number(), "expected a ':section', found", first(t));
      const std::string_view section = first(t);
      if (text::iequals(section, ":units")) {
        UPE_TRY(units(f, line, have_line));
      } else if (text::iequals(section, ":root")) {
        UPE_TRY(root(f, line, have_line));
      } else if (text::iequals(section, ":bonedata")) {
        UPE_TRY(bonedata(f, line, have_line));
      } else if (text::iequals(section, ":hierarchy")) {
        UPE_TRY(hierarchy(f, line, have_line));
      } else {
        // :version, :name, :documentation and unknown sections: skip the body.
        have_line = skip_section(line);
      }
    }
    if (f.bones.size() < 2) return err("ASF", lines_.line_number(), "no bones (missing :bonedata)");
    if (!f.has_hierarchy) return err("ASF", lines_.line_number(), "missing :hierarchy");
    for (std::size_t b = 1; b < f.bones.size(); ++b)
      if (f.bones[b].parent < 0)
        return Status::error(ErrorCode::parse_error, "ASF line %d: bone '%s' is not in the :hierarchy", f.bones[b].line,
                             text::TokenExcerpt(f.bones[b].name).c_str());
    return Status::ok();
  }

 private:
  static std::string_view first(std::string_view s) {
    std::string_view tok;
    return text::next_token(s, tok) ? tok : std::string_view();
  }

  // Next data line; sets `section_end` when it starts a new section.
  bool next_in_section(std::string_view& line, bool& more) {
    more = lines_.next_data(line);
    return more && text::trim(line)[0] != ':';
  }

  bool skip_section(std::string_view& line) {
    bool more = false;
    while (next_in_section(line, more)) {
    }
    return more;
  }

  [[nodiscard]] Status units(AsfFile& f, std::string_view& line, bool& more) {
    while (next_in_section(line, more)) {
      std::string_view rest = line, key, value;
      (void)text::next_token(rest, key);
      if (!text::next_token(rest, value)) return err_token("ASF", lines_.line_number(), "no value for unit", key);
      if (text::iequals(key, "length")) {
        double v = 0.0;
        if (!text::parse_double(value, v) || !(v > 0.0))
          return err_token("ASF", lines_.line_number(), "length unit must be a positive number, found", value);
        f.length_unit = v;
        f.has_length_unit = true;
      } else if (text::iequals(key, "angle")) {
        if (text::iequals(value, "deg"))
          f.angle_to_rad = kPi / 180.0;
        else if (text::iequals(value, "rad"))
          f.angle_to_rad = 1.0;
        else
          return err_token("ASF", lines_.line_number(), "angle unit must be deg or rad, found", value);
      }  // mass and unknown keys carry nothing we use
    }
    return Status::ok();
  }

  [[nodiscard]] Status root(AsfFile& f, std::string_view& line, bool& more) {
    RawBone& r = f.bones[0];
    r.line = lines_.line_number();
    while (next_in_section(line, more)) {
      const int ln = lines_.line_number();
      std::string_view rest = line, key, tok;
      (void)text::next_token(rest, key);
      if (text::iequals(key, "order")) {
        r.dof_count = 0;
        while (text::next_token(rest, tok)) {
          AsfDof d;
          if (!parse_dof(tok, d)) return err_token("ASF", ln, "unknown root channel", tok);
          for (int k = 0; k < r.dof_count; ++k)
            if (r.dofs[k] == d) return err_token("ASF", ln, "root channel listed twice:", tok);
          if (r.dof_count == 6) return err("ASF", ln, "more than 6 root channels");
          r.dofs[r.dof_count++] = d;
        }
      } else if (text::iequals(key, "axis")) {
        if (!text::next_token(rest, tok) || !parse_axis_order(tok, r.axis_order))
          return err("ASF", ln, "root axis must be an order like XYZ");
      } else if (text::iequals(key, "position")) {
        double v[3];
        UPE_TRY(numbers(rest, ln, 3, v, "position needs 3 numbers"));
        f.root_position = glm::dvec3(v[0], v[1], v[2]);
      } else if (text::iequals(key, "orientation")) {
        UPE_TRY(numbers(rest, ln, 3, r.axis, "orientation needs 3 numbers"));
      } else {
        return err_token("ASF", ln, "unknown :root key", key);
      }
    }
    return Status::ok();
  }

  [[nodiscard]] Status bonedata(AsfFile& f, std::string_view& line, bool& more) {
    bool in_bone = false;
    while (next_in_section(line, more)) {
      const int ln = lines_.line_number();
      std::string_view rest = line, key;
      (void)text::next_token(rest, key);
      if (text::iequals(key, "begin")) {
        if (in_bone) return err("ASF", ln, "'begin' inside a bone (missing 'end')");
        if (f.bones.size() >= static_cast<std::size_t>(Skeleton::kMaxJoints))
          return Status::error(ErrorCode::too_many_joints, "ASF line %d: more than %d bones", ln, Skeleton::kMaxJoints);
        f.bones.emplace_back();
        f.bones.back().line = ln;
        in_bone = true;
        continue;
      }
      if (!in_bone) return err_token("ASF", ln, "expected 'begin', found", key);
      RawBone& b = f.bones.back();
      if (text::iequals(key, "end")) {
        UPE_TRY(finish_bone(f, b));
        in_bone = false;
      } else {
        UPE_TRY(bone_key(b, key, rest, ln));
      }
    }
    if (in_bone) return err("ASF", lines_.line_number(), "bone not closed with 'end'");
    return Status::ok();
  }

  [[nodiscard]] Status bone_key(RawBone& b, std::string_view key, std::string_view rest, int ln) {
    std::string_view tok;
    if (text::iequals(key, "name")) {
      if (!text::next_token(rest, tok)) return err("ASF", ln, "bone name missing");
      b.name = std::string(tok);
      b.has_name = true;
    } else if (text::iequals(key, "direction")) {
      double v[3];
      UPE_TRY(numbers(rest, ln, 3, v, "direction needs 3 numbers"));
      b.direction = glm::dvec3(v[0], v[1], v[2]);
      b.has_direction = true;
    } else if (text::iequals(key, "length")) {
      UPE_TRY(numbers(rest, ln, 1, &b.length, "length needs a number"));
      if (b.length < 0.0) return err("ASF", ln, "negative bone length");
      b.has_length = true;
    } else if (text::iequals(key, "axis")) {
      UPE_TRY(numbers(rest, ln, 3, b.axis, "axis needs 3 angles and an order"));
      if (!text::next_token(rest, tok) || !parse_axis_order(tok, b.axis_order))
        return err("ASF", ln, "axis needs an order like XYZ after the 3 angles");
    } else if (text::iequals(key, "dof")) {
      b.dof_count = 0;
      while (text::next_token(rest, tok)) {
        AsfDof d;
        if (!parse_dof(tok, d)) return err_token("ASF", ln, "unsupported dof", tok);
        if (d != AsfDof::rx && d != AsfDof::ry && d != AsfDof::rz)
          return err_token("ASF", ln, "translation dofs on bones are not supported:", tok);
        for (int k = 0; k < b.dof_count; ++k)
          if (b.dofs[k] == d) return err_token("ASF", ln, "dof listed twice:", tok);
        b.dofs[b.dof_count++] = d;
      }
    }
    // id, limits (and their "(lo hi)" continuation lines), bodymass, cofmass,
    // unknown keys: nothing we use.
    return Status::ok();
  }

  [[nodiscard]] Status finish_bone(const AsfFile& f, RawBone& b) {
    if (!b.has_name) return err("ASF", b.line, "bone without a name");
    if (!b.has_direction || !b.has_length)
      return Status::error(ErrorCode::parse_error, "ASF line %d: bone '%s' needs direction and length", b.line,
                           text::TokenExcerpt(b.name).c_str());
    const double n = glm::length(b.direction);
    if (n > 1e-12)
      b.direction /= n;  // a unit vector by the format; renormalise the rounded text
    else if (b.length > 0.0)
      return err("ASF", b.line, "zero direction with a non-zero length");
    for (std::size_t k = 0; k + 1 < f.bones.size(); ++k)
      if (f.bones[k].name == b.name)
        return Status::error(ErrorCode::parse_error, "ASF line %d: bone name '%s' is used twice", b.line,
                             text::TokenExcerpt(b.name).c_str());
    return Status::ok();
  }

  [[nodiscard]] static int find_bone(const AsfFile& f, std::string_view name) {
    for (std::size_t k = 0; k < f.bones.size(); ++k)
      if (f.bones[k].name == name) return static_cast<int>(k);
    return -1;
  }

  [[nodiscard]] Status hierarchy(AsfFile& f, std::string_view& line, bool& more) {
    bool open = false, closed = false;
    while (next_in_section(line, more)) {
      const int ln = lines_.line_number();
      std::string_view rest = line, tok;
      (void)text::next_token(rest, tok);
      if (text::iequals(tok, "begin")) {
        if (open || closed) return err("ASF", ln, "a second 'begin' in :hierarchy");
        open = true;
        continue;
      }
      if (text::iequals(tok, "end")) {
        if (!open) return err("ASF", ln, "'end' without 'begin' in :hierarchy");
        open = false;
        closed = true;
        continue;
      }
      if (!open) return err_token("ASF", ln, "expected 'begin' in :hierarchy, found", tok);
      const int parent = find_bone(f, tok);
      if (parent < 0) return err_token("ASF", ln, "unknown bone", tok);
      while (text::next_token(rest, tok)) {
        const int child = find_bone(f, tok);
        if (child < 0) return err_token("ASF", ln, "unknown bone", tok);
        if (child == 0) return err("ASF", ln, "the root cannot be a child");
        if (f.bones[static_cast<std::size_t>(child)].parent >= 0)
          return err_token("ASF", ln, "bone has two parents (or a cycle):", tok);
        f.bones[static_cast<std::size_t>(child)].parent = parent;
        f.bones[static_cast<std::size_t>(parent)].children.push_back(child);
      }
    }
    if (open) return err("ASF", lines_.line_number(), ":hierarchy not closed with 'end'");
    f.has_hierarchy = true;
    return Status::ok();
  }

  text::LineCursor lines_;
};

// Depth-first order of the bones from the root (children in listed order).
// Every bone has at most one parent and the root none, so each bone is
// visited at most once; parse() rejected bones without a parent, so a bone
// left unvisited sits on a cycle that does not reach the root.
[[nodiscard]] inline Status depth_first(const AsfFile& f, std::vector<int>& order) {
  order.clear();
  std::vector<char> visited(f.bones.size(), 0);
  std::vector<int> stack{0};
  while (!stack.empty()) {
    const int b = stack.back();
    stack.pop_back();
    order.push_back(b);
    visited[static_cast<std::size_t>(b)] = 1;
    const std::vector<int>& ch = f.bones[static_cast<std::size_t>(b)].children;
    for (std::size_t k = ch.size(); k-- > 0;) stack.push_back(ch[k]);
  }
  for (std::size_t b = 0; b < f.bones.size(); ++b)
    if (visited[b] == 0)
      return Status::error(ErrorCode::parse_error,
                           "ASF line %d: bone '%s' is on a :hierarchy cycle, not under the root", f.bones[b].line,
                           text::TokenExcerpt(f.bones[b].name).c_str());
  return Status::ok();
}

// Metres per file unit from ASF `:units length` (lengths are inches / length).
[[nodiscard]] inline double file_unit(double length_unit, const char*& name) {
  name = std::abs(length_unit - 0.45) < 1e-9 ? "cmu_units" : "asf_inches_over_length";
  return 0.0254 / length_unit;
}

// Parses an ASF and converts it with `conv`, or, when null, with the
// conventions inferred from its rest pose (an ASF alone has no animation).
[[nodiscard]] inline Status build_skeleton(std::string_view asf_text, const AsfAmcOptions& options,
                                           const convention::Resolved* conv, AsfSkeleton& out) {
  out = AsfSkeleton{};
  AsfFile f;
  UPE_TRY(AsfParser(asf_text).parse(f));
  std::vector<int> order;
  UPE_TRY(depth_first(f, order));

  // Raw skeleton in file units (end sites always, for the inference).
  convention::RawSkeleton raw;
  std::vector<int> joint_of_bone(f.bones.size(), -1);
  std::vector<int> bone_of_joint;
  for (const int b : order) {
    const RawBone& rb = f.bones[static_cast<std::size_t>(b)];
    const int parent_joint = b == 0 ? -1 : joint_of_bone[static_cast<std::size_t>(rb.parent)];
    glm::dvec3 offset = f.root_position;
    if (b != 0) {
      const RawBone& pb = f.bones[static_cast<std::size_t>(rb.parent)];
      offset = rb.parent == 0 ? glm::dvec3(0.0) : pb.direction * pb.length;
    }
    joint_of_bone[static_cast<std::size_t>(b)] = static_cast<int>(raw.names.size());
    raw.names.push_back(rb.name);
    raw.parents.push_back(parent_joint);
    raw.offsets.push_back(offset);
    raw.is_end_site.push_back(0);
    bone_of_joint.push_back(b);
    if (b != 0 && rb.children.empty()) {
      raw.names.push_back(rb.name + "_end");
      raw.parents.push_back(joint_of_bone[static_cast<std::size_t>(b)]);
      raw.offsets.push_back(rb.direction * rb.length);
      raw.is_end_site.push_back(1);
      bone_of_joint.push_back(-1);
    }
  }
  for (std::size_t j = 0; j < raw.names.size(); ++j)
    for (std::size_t k = j + 1; k < raw.names.size(); ++k)
      if (raw.names[j] == raw.names[k])
        return Status::error(ErrorCode::parse_error, "ASF: joint name '%s' is used twice",
                             text::TokenExcerpt(raw.names[k]).c_str());

  const char* unit = "";
  const double file_scale = file_unit(f.length_unit, unit);
  if (conv != nullptr) {
    out.conv = *conv;
  } else {
    Skeleton rest;
    for (std::size_t j = 0; j < raw.names.size(); ++j)
      rest.add_joint(raw.names[j], raw.parents[j], glm::vec3(raw.offsets[j]));
    convention::Samples samples;
    UPE_TRY(convention::sample_clip(rest, Motion{}, samples));
    UPE_TRY(convention::resolve(raw.names, raw.parents, samples, static_cast<double>(options.scale), file_scale, unit,
                                options.up, options.forward, out.conv));
  }

  std::vector<int> out_index(raw.names.size(), -1);
  for (std::size_t j = 0; j < raw.names.size(); ++j) {
    if (raw.is_end_site[j] != 0 && !options.keep_end_sites) continue;
    const int p = raw.parents[j];
    out_index[j] = out.skeleton.add_joint(raw.names[j], p < 0 ? -1 : out_index[static_cast<std::size_t>(p)],
                                          convention::convert_vector(out.conv, raw.offsets[j]));
  }
  if (out.skeleton.joint_count() > Skeleton::kMaxJoints)
    return Status::error(ErrorCode::too_many_joints, "ASF: %d joints, the maximum is %d", out.skeleton.joint_count(),
                         Skeleton::kMaxJoints);
  UPE_TRY(validate_skeleton(out.skeleton));

  out.bones.resize(f.bones.size());
  for (std::size_t b = 0; b < f.bones.size(); ++b) {
    const RawBone& rb = f.bones[b];
    AsfBone& ob = out.bones[b];
    ob.name = rb.name;
    ob.line = rb.line;
    ob.joint = out_index[static_cast<std::size_t>(joint_of_bone[b])];
    ob.dof_count = rb.dof_count;
    for (int k = 0; k < rb.dof_count; ++k) ob.dofs[k] = rb.dofs[k];
    const double angles[3] = {rb.axis[0] * f.angle_to_rad, rb.axis[1] * f.angle_to_rad, rb.axis[2] * f.angle_to_rad};
    ob.c = rotation_xyz_order(rb.axis_order, angles);
  }
  out.root_position = f.root_position;
  out.angle_to_rad = f.angle_to_rad;
  out.length_unit = f.length_unit;
  return Status::ok();
}

}  // namespace asf_detail

// An ASF alone: conventions from its rest pose (docs/CONVENTIONS.md).
[[nodiscard]] inline Status parse_asf(std::string_view asf_text, const AsfAmcOptions& options, AsfSkeleton& out) {
  return asf_detail::build_skeleton(asf_text, options, nullptr, out);
}

namespace asf_detail {

// One frame's values for one bone, then its local rotation / translation.
struct BonePose {
  double rot[3] = {0, 0, 0};  // rx, ry, rz, radians
  double trans[3] = {0, 0, 0};
  bool trans_set[3] = {false, false, false};
  char rot_order[3] = {'X', 'Y', 'Z'};  // order of the dofs as listed
  int rot_count = 0;
  bool seen = false;
};

[[nodiscard]] inline glm::dquat dof_rotation(const BonePose& p) {
  // First listed, first applied; axes not listed are zero, so their place in
  // the product does not matter.
  glm::dquat q(1, 0, 0, 0);
  for (int k = 0; k < p.rot_count; ++k) {
    const int axis = p.rot_order[k] - 'X';
    q = glm::angleAxis(p.rot[axis], unit_axis(p.rot_order[k])) * q;
  }
  return q;
}

class AmcReader {
 public:
  AmcReader(std::string_view t, const AsfSkeleton& asf, Motion& m)
      : lines_(t), asf_(asf), m_(m), poses_(asf.bones.size()) {}

  [[nodiscard]] Status read() {
    double angle = asf_.angle_to_rad;
    long long expected_frame = -1;
    bool in_frame = false;
    int frame_line = 0;
    std::string_view line;
    while (lines_.next_data(line)) {
      const int ln = lines_.line_number();
      std::string_view rest = line, tok;
      (void)text::next_token(rest, tok);
      if (tok[0] == ':') {
        if (in_frame || m_.frame_count > 0) return err_token("AMC", ln, "header keyword after the first frame:", tok);
        if (text::iequals(tok, ":DEGREES")) angle = kPi / 180.0;
        if (text::iequals(tok, ":RADIANS")) angle = 1.0;
        continue;  // :FULLY-SPECIFIED and others
      }
      long long number = 0;
      if (text::trim(rest).empty() && text::parse_int(tok, -1000000000LL, 1000000000LL, number)) {
        if (in_frame) UPE_TRY(emit_frame(frame_line));
        frame_line = ln;
        if (expected_frame >= 0 && number != expected_frame)
          return Status::error(ErrorCode::parse_error, "AMC line %d: frame %lld, expected %lld", ln, number,
                               expected_frame);
        expected_frame = number + 1;
        in_frame = true;
        continue;
      }
      if (!in_frame) return err_token("AMC", ln, "expected a frame number, found", tok);
      UPE_TRY(bone_line(tok, rest, ln, angle));
    }
    if (in_frame) UPE_TRY(emit_frame(frame_line));
    return Status::ok();
  }

 private:
  [[nodiscard]] Status bone_line(std::string_view name, std::string_view rest, int ln, double angle) {
    int b = -1;
    for (std::size_t k = 0; k < asf_.bones.size(); ++k)
      if (asf_.bones[k].name == name) {
        b = static_cast<int>(k);
        break;
      }
    if (b < 0) return err_token("AMC", ln, "unknown bone", name);
    const AsfBone& bone = asf_.bones[static_cast<std::size_t>(b)];
    BonePose& p = poses_[static_cast<std::size_t>(b)];
    if (p.seen) return err_token("AMC", ln, "bone given twice in one frame:", name);
    p.seen = true;
    const int count = text::count_tokens(rest);
    if (count != bone.dof_count)
      return Status::error(ErrorCode::parse_error, "AMC line %d: bone '%s' has %d values, expected %d", ln,
                           text::TokenExcerpt(name).c_str(), count, bone.dof_count);
    p.rot_count = 0;
    std::string_view tok;
    for (int k = 0; k < bone.dof_count; ++k) {
      (void)text::next_token(rest, tok);
      double v = 0.0;
      if (!text::parse_double(tok, v)) return err_token("AMC", ln, "bad number", tok);
      const int d = static_cast<int>(bone.dofs[k]);
      if (d <= static_cast<int>(AsfDof::rz)) {
        p.rot[d] = v * angle;
        p.rot_order[p.rot_count++] = static_cast<char>('X' + d);
      } else {
        const int axis = d - static_cast<int>(AsfDof::tx);
        p.trans[axis] = v;
        p.trans_set[axis] = true;
      }
    }
    return Status::ok();
  }

  // Every bone with degrees of freedom must appear in every frame (CMU files
  // are fully specified). This also bounds memory by the text size: a file of
  // bare frame numbers cannot make the reader allocate joint_count poses each.
  [[nodiscard]] Status emit_frame(int frame_line) {
    for (std::size_t b = 0; b < asf_.bones.size(); ++b)
      if (asf_.bones[b].dof_count > 0 && !poses_[b].seen)
        return Status::error(ErrorCode::parse_error, "AMC line %d: the frame does not give bone '%s'", frame_line,
                             text::TokenExcerpt(asf_.bones[b].name).c_str());
    const std::size_t n = static_cast<std::size_t>(asf_.skeleton.joint_count());
    const std::size_t base = m_.local_rotations.size();
    m_.local_rotations.resize(base + n, glm::quat(1, 0, 0, 0));
    for (std::size_t b = 0; b < asf_.bones.size(); ++b) {
      const AsfBone& bone = asf_.bones[b];
      BonePose& p = poses_[b];
      const glm::dquat q = bone.c * dof_rotation(p) * glm::conjugate(bone.c);
      m_.local_rotations[base + static_cast<std::size_t>(bone.joint)] = convention::convert_rotation(asf_.conv, q);
      if (b == 0) {
        // Absolute translation; components without a channel keep `position`.
        glm::dvec3 t = asf_.root_position;
        for (int k = 0; k < 3; ++k)
          if (p.trans_set[k]) t[k] = p.trans[k];
        m_.root_translations.push_back(convention::convert_vector(asf_.conv, t));
      }
      p = BonePose{};
    }
    ++m_.frame_count;
    return Status::ok();
  }

  text::LineCursor lines_;
  const AsfSkeleton& asf_;
  Motion& m_;
  std::vector<BonePose> poses_;
};

}  // namespace asf_detail

// Reads an AMC against a parsed ASF.
[[nodiscard]] inline Status parse_amc(std::string_view amc_text, const AsfSkeleton& asf, const AsfAmcOptions& options,
                                      Motion& out) {
  out = Motion{};
  if (asf.bones.empty() || asf.skeleton.joint_count() == 0)
    return Status::error(ErrorCode::invalid_argument, "parse_amc: the ASF skeleton is empty");
  if (!(options.frame_time > 0.0) || !std::isfinite(options.frame_time))
    return Status::error(ErrorCode::invalid_argument, "frame_time must be > 0, got %g", options.frame_time);
  Motion m;
  m.joint_count = asf.skeleton.joint_count();
  m.frame_time = options.frame_time;
  UPE_TRY(asf_detail::AmcReader(amc_text, asf, m).read());
  out = std::move(m);
  return Status::ok();
}

[[nodiscard]] inline Status parse_asf_amc(std::string_view asf_text, std::string_view amc_text,
                                          const AsfAmcOptions& options, Skeleton& out_skeleton, Motion& out_motion,
                                          AsfAmcInfo* info = nullptr, convention::Resolved* conventions = nullptr) {
  out_skeleton = Skeleton{};
  out_motion = Motion{};
  // Once in the file's own units and axes, End Sites kept, to infer the
  // conventions from the animation; then converted.
  AsfAmcOptions file_space = options;
  file_space.keep_end_sites = true;
  const convention::Resolved identity;
  AsfSkeleton asf;
  UPE_TRY(asf_detail::build_skeleton(asf_text, file_space, &identity, asf));
  UPE_TRY(parse_amc(amc_text, asf, file_space, out_motion));
  convention::Samples samples;
  UPE_TRY(convention::sample_clip(asf.skeleton, out_motion, samples));
  const char* unit = "";
  const double file_scale = asf_detail::file_unit(asf.length_unit, unit);
  convention::Resolved conv;
  UPE_TRY(convention::resolve(asf.skeleton.names, asf.skeleton.parents, samples, static_cast<double>(options.scale),
                              file_scale, unit, options.up, options.forward, conv));
  out_motion = Motion{};
  UPE_TRY(asf_detail::build_skeleton(asf_text, options, &conv, asf));
  UPE_TRY(parse_amc(amc_text, asf, options, out_motion));
  if (info != nullptr) {
    info->scale_applied = static_cast<float>(asf.conv.scale);
    info->unit_name = asf.conv.unit_name;
    info->source_up = asf.conv.source_up;
    info->source_forward = asf.conv.source_forward;
    info->bone_count = static_cast<int>(asf.bones.size());
    info->frame_count = out_motion.frame_count;
  }
  if (conventions != nullptr) *conventions = conv;
  out_skeleton = std::move(asf.skeleton);
  return Status::ok();
}

// Reads both files; io_error when either cannot be read.
[[nodiscard]] inline Status read_asf_amc_files(const std::string& asf_path, const std::string& amc_path,
                                               const AsfAmcOptions& options, Skeleton& out_skeleton, Motion& out_motion,
                                               AsfAmcInfo* info = nullptr,
                                               convention::Resolved* conventions = nullptr) {
  out_skeleton = Skeleton{};
  out_motion = Motion{};
  std::string asf, amc;
  UPE_TRY(text::read_file(asf_path.c_str(), asf));
  UPE_TRY(text::read_file(amc_path.c_str(), amc));
  return parse_asf_amc(asf, amc, options, out_skeleton, out_motion, info, conventions);
}

}  // namespace upe
