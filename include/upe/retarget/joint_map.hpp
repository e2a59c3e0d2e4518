// Joint mapping by name: a skeleton's joints -> the anchor joints (anchor.hpp),
// for skeletons without a module of their own (encoded through the presets).
// A name is parsed into (side, key) and each anchor joint takes the first key
// present from its list; overrides win. Load time only (allocates).
// Contract: training/MODULE_CONTRACT.md section 1
// Name parsing and keys per anchor joint: docs/RUNTIME.md, "retarget/joint_map.hpp".
#pragma once

#include <cstring>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include "upe/retarget/anchor.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

// The anchor joints every mapped skeleton must have.
[[nodiscard]] inline bool anchor_joint_required(int i) {
  using A = AnchorJoint;
  for (A a : {A::pelvis, A::left_hip, A::right_hip, A::left_knee, A::right_knee, A::left_ankle, A::right_ankle, A::neck,
              A::head})
    if (i == anchor_index(a)) return true;
  return i >= anchor_index(A::left_shoulder) && i <= anchor_index(A::right_wrist);
}

struct JointNameOverride {
  std::string_view anchor_joint;    // e.g. "left_knee"
  std::string_view skeleton_joint;  // exact skeleton name; empty: leave unmapped
};

struct JointMap {
  int joint[kAnchorJointCount];  // skeleton joint index per anchor joint, -1 = unmapped
  JointMap() {
    for (int& j : joint) j = -1;
  }
  [[nodiscard]] int mapped_count() const {
    int n = 0;
    for (int j : joint) n += j >= 0;
    return n;
  }
  [[nodiscard]] int& operator[](AnchorJoint a) { return joint[anchor_index(a)]; }
  [[nodiscard]] int operator[](AnchorJoint a) const { return joint[anchor_index(a)]; }
  [[nodiscard]] int operator[](std::string_view anchor_name) const {
    const int i = anchor_joint_index(anchor_name);
    return i < 0 ? -1 : joint[i];
  }
};

struct ParsedJointName {
  int side = 0;     // +1 left, -1 right, 0 none
  std::string key;  // side-less, lower case, e.g. "upperarm", "index1"
};

namespace detail {

[[nodiscard]] inline char lower_ascii(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }
[[nodiscard]] inline bool is_upper(char c) { return c >= 'A' && c <= 'Z'; }
[[nodiscard]] inline bool is_lower(char c) { return c >= 'a' && c <= 'z'; }
[[nodiscard]] inline bool is_digit(char c) { return c >= '0' && c <= '9'; }
[[nodiscard]] inline bool is_alnum(char c) { return is_upper(c) || is_lower(c) || is_digit(c); }

[[nodiscard]] inline bool starts_with_ci(std::string_view s, std::string_view p) {
  if (s.size() < p.size()) return false;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (lower_ascii(s[i]) != lower_ascii(p[i])) return false;
  return true;
}

[[nodiscard]] inline std::vector<std::string> name_tokens(std::string_view s) {
  std::vector<std::string> out;
  std::string cur;
  auto flush = [&] {
    if (cur.empty()) return;
    std::string t;
    for (char c : cur) t += lower_ascii(c);
    if (is_digit(t[0])) {  // drop leading zeros
      std::size_t k = 0;
      while (k + 1 < t.size() && t[k] == '0') ++k;
      t = t.substr(k);
    }
    out.push_back(t);
    cur.clear();
  };
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (!is_alnum(c)) {
      flush();
      continue;
    }
    if (!cur.empty()) {
      const char p = cur.back();
      const bool boundary = (is_lower(p) && is_upper(c)) || (is_digit(p) != is_digit(c)) ||
                            (is_upper(p) && is_upper(c) && i + 1 < s.size() && is_lower(s[i + 1]));
      if (boundary) flush();
    }
    cur += c;
  }
  flush();
  return out;
}

struct KeyList {
  const char* keys[12];
};

// Every key the rules know (for the ASF/Daz "l"/"r" + key split).
[[nodiscard]] inline bool known_key(std::string_view k) {
  static const char* kKeys[] = {"hips",  "pelvis",   "hip",     "upleg",    "upperleg", "thigh",    "femur", "leg",
                                "knee",  "shin",     "calf",    "lowerleg", "tibia",    "foot",     "ankle", "toebase",
                                "toe",   "toes",     "ball",    "clavicle", "collar",   "shoulder", "arm",   "upperarm",
                                "shldr", "humerus",  "forearm", "elbow",    "lowerarm", "radius",   "wrist", "hand",
                                "head",  "thumb",    "index",   "middle",   "mid",      "ring",     "pinky", "little",
                                "neck",  "hipjoint", "fingers"};
  for (const char* x : kKeys)
    if (k == x) return true;
  return false;
}

[[nodiscard]] inline bool is_finger_word(std::string_view t) {
  return t == "thumb" || t == "index" || t == "middle" || t == "mid" || t == "ring" || t == "pinky" || t == "little";
}

}  // namespace detail

[[nodiscard]] inline ParsedJointName parse_joint_name(std::string_view name) {
  ParsedJointName out;
  const std::size_t cut = name.find_last_of(":|");
  if (cut != std::string_view::npos) name = name.substr(cut + 1);
  for (std::string_view p : {"mixamorig_", "bip001 ", "bip01 ", "bip001_", "bip01_", "def-", "b_"})
    if (detail::starts_with_ci(name, p)) name = name.substr(p.size());
  std::vector<std::string> t = detail::name_tokens(name);
  std::vector<std::string> rest;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const std::string& w = t[i];
    if (out.side == 0 && (w == "l" || w == "left")) {
      out.side = 1;
      continue;
    }
    if (out.side == 0 && (w == "r" || w == "right")) {
      out.side = -1;
      continue;
    }
    rest.push_back(w);
  }
  // "lfemur", "rhand", "lthumb": a glued side letter before a known key.
  if (out.side == 0 && !rest.empty() && rest[0].size() > 1 && (rest[0][0] == 'l' || rest[0][0] == 'r') &&
      !detail::known_key(rest[0]) && detail::known_key(rest[0].substr(1))) {
    out.side = rest[0][0] == 'l' ? 1 : -1;
    rest[0] = rest[0].substr(1);
  }
  // Godot / Unity phalanx words -> numbers.
  const bool thumb = !rest.empty() && rest[0] == "thumb";
  std::string key;
  for (std::size_t i = 0; i < rest.size(); ++i) {
    std::string w = rest[i];
    if (w == "bend") continue;
    if (w == "hand" && i + 1 < rest.size() && detail::is_finger_word(rest[i + 1])) continue;
    // Rigify's finger prefix ("f_index.01.L").
    if (w == "f" && i + 1 < rest.size() && detail::is_finger_word(rest[i + 1])) continue;
    if (w == "mid") w = "middle";
    if (w == "little") w = "pinky";
    if (w == "metacarpal") w = "1";
    if (w == "proximal") w = thumb ? "2" : "1";
    if (w == "intermediate") w = "2";
    if (w == "distal") w = "3";
    key += w;
  }
  out.key = key;
  return out;
}

namespace detail {

struct Candidate {
  int joint;
  ParsedJointName parsed;
};

[[nodiscard]] inline int find_key(const std::vector<Candidate>& c, int side, std::initializer_list<const char*> keys) {
  for (const char* k : keys)
    for (const Candidate& x : c)
      if (x.parsed.side == side && x.parsed.key == k) return x.joint;
  return -1;
}

[[nodiscard]] inline bool is_spine_key(const std::string& k) {
  for (const char* p : {"spine", "chest", "abdomen", "lowerback", "upperback", "thorax", "torso"})
    if (k.find(p) != std::string::npos) return true;
  return false;
}
[[nodiscard]] inline bool is_neck_key(const std::string& k) {
  return k.compare(0, 4, "neck") == 0 || k == "lowerneck" || k == "upperneck";
}

}  // namespace detail

namespace detail {
[[nodiscard]] inline Status map_joints_by_name_unguarded(const Skeleton& s, Span<const JointNameOverride> overrides,
                                                         JointMap& out) {
  using detail::find_key;
  // The ancestor walks below rely on parents before children (no cycles).
  if (const Status st = validate_skeleton(s); !st)
    return Status::error(st.code(), "map_joints_by_name: %s", st.message());
  const int n = s.joint_count();
  std::vector<detail::Candidate> c;
  for (int j = 0; j < n; ++j) c.push_back({j, parse_joint_name(s.names[static_cast<std::size_t>(j)])});
  JointMap m;
  m[AnchorJoint::pelvis] = find_key(c, 0, {"hips", "pelvis", "hip", "root"});
  const char* sides[2] = {"left_", "right_"};
  for (int si = 0; si < 2; ++si) {
    const int side = si == 0 ? 1 : -1;
    auto set = [&](const char* what, int j) { m.joint[anchor_joint_index(std::string(sides[si]) + what)] = j; };
    set("hip", find_key(c, side, {"upleg", "upperleg", "thigh", "hip", "femur"}));
    set("knee", find_key(c, side, {"leg", "knee", "shin", "calf", "lowerleg", "tibia"}));
    set("ankle", find_key(c, side, {"foot", "ankle"}));
    set("foot", find_key(c, side, {"toebase", "toe", "toes", "ball", "toe0"}));
    const int clav = find_key(c, side, {"clavicle", "collar"});
    set("collar", clav >= 0 ? clav : find_key(c, side, {"shoulder"}));
    set("shoulder", clav >= 0 ? find_key(c, side, {"arm", "upperarm", "shldr", "humerus", "shoulder"})
                              : find_key(c, side, {"arm", "upperarm", "shldr", "humerus"}));
    set("elbow", find_key(c, side, {"forearm", "elbow", "lowerarm", "radius"}));
    set("wrist", find_key(c, side, {"wrist", "hand"}));
    static const char* kFingers[] = {"index", "middle", "pinky", "ring", "thumb"};
    for (const char* f : kFingers)
      for (int k = 1; k <= 3; ++k) {
        const std::string key = std::string(f) + std::to_string(k);
        int j = find_key(c, side, {key.c_str()});
        if (j < 0 && k == 1) j = find_key(c, side, {f});  // "LThumb", "Index.L"
        set(key.c_str(), j);
      }
  }
  // Head, neck (the neck-named ancestor nearest the head), spine chain.
  const int head = find_key(c, 0, {"head"});
  m[AnchorJoint::head] = head;
  if (head >= 0) {
    for (int a = s.parents[static_cast<std::size_t>(head)]; a >= 0; a = s.parents[static_cast<std::size_t>(a)])
      if (detail::is_neck_key(c[static_cast<std::size_t>(a)].parsed.key) &&
          c[static_cast<std::size_t>(a)].parsed.side == 0) {
        m[AnchorJoint::neck] = a;
        break;
      }
    std::vector<int> spine;  // root-most first
    const int from = m[AnchorJoint::neck] >= 0 ? m[AnchorJoint::neck] : head;
    for (int a = s.parents[static_cast<std::size_t>(from)]; a >= 0 && a != m[AnchorJoint::pelvis];
         a = s.parents[static_cast<std::size_t>(a)]) {
      const detail::Candidate& x = c[static_cast<std::size_t>(a)];
      const glm::vec3& t = s.rest_translations[static_cast<std::size_t>(a)];
      if (x.parsed.side == 0 && detail::is_spine_key(x.parsed.key) && (t.x * t.x + t.y * t.y + t.z * t.z) > 1e-10f)
        spine.insert(spine.begin(), a);
    }
    if (!spine.empty()) {
      m[AnchorJoint::spine1] = spine.front();
      if (spine.size() >= 2) m[AnchorJoint::spine3] = spine.back();
      if (spine.size() >= 3) m[AnchorJoint::spine2] = spine[spine.size() / 2];
    }
  }
  for (const JointNameOverride& o : overrides) {
    const int a = anchor_joint_index(o.anchor_joint);
    if (a < 0)
      return Status::error(ErrorCode::unknown_joint, "joint map override: '%.*s' is not an anchor joint",
                           static_cast<int>(o.anchor_joint.size()), o.anchor_joint.data());
    if (o.skeleton_joint.empty()) {
      m.joint[a] = -1;
      continue;
    }
    const int j = s.find(o.skeleton_joint);
    if (j < 0)
      return Status::error(ErrorCode::unknown_joint, "joint map override %s -> '%.*s': the skeleton has no such joint",
                           kAnchorJointNames[a], static_cast<int>(o.skeleton_joint.size()), o.skeleton_joint.data());
    m.joint[a] = j;
  }
  for (int a = 0; a < kAnchorJointCount; ++a)
    for (int b = a + 1; b < kAnchorJointCount; ++b)
      if (m.joint[a] >= 0 && m.joint[a] == m.joint[b])
        return Status::error(
            ErrorCode::invalid_argument, "joint map: skeleton joint '%s' is mapped to both %s and %s (add an override)",
            s.names[static_cast<std::size_t>(m.joint[a])].c_str(), kAnchorJointNames[a], kAnchorJointNames[b]);
  std::string missing;
  int n_missing = 0;
  for (int a = 0; a < kAnchorJointCount; ++a)
    if (anchor_joint_required(a) && m.joint[a] < 0) {
      missing += (n_missing++ ? ", " : "");
      missing += kAnchorJointNames[a];
    }
  if (n_missing > 0)
    return Status::error(ErrorCode::unknown_joint, "joint map: %d required joints unmapped: %s (add overrides)",
                         n_missing, missing.c_str());
  out = m;
  return Status::ok();
}
}  // namespace detail

// Maps by the rules above, then applies `overrides`. Errors: those of
// validate_skeleton (prefixed "map_joints_by_name: "), unknown_joint (an
// override names an anchor or skeleton joint that does not exist, or required
// joints are unmapped: the message lists them), invalid_argument (one skeleton
// joint mapped to two anchor joints), out_of_memory (no exception escapes).
[[nodiscard]] inline Status map_joints_by_name(const Skeleton& s, Span<const JointNameOverride> overrides,
                                               JointMap& out) {
  return detail::catch_allocation_failure(
      "map_joints_by_name", [&]() -> Status { return detail::map_joints_by_name_unguarded(s, overrides, out); });
}

}  // namespace upe
