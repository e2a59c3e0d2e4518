// Automatic humanoid mapping: a skeleton's joints -> the anchor joints
// (anchor.hpp, joint_map.hpp) from the joint tree and the geometry of one
// representative pose (`world_rest`: metres, Y up), with names only as
// tie-breakers. Nothing is assumed about which world axis is the character's
// front or left. Load time only (allocates).
// Algorithm, signals, overrides: docs/RUNTIME.md, "retarget/humanoid_map.hpp".
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "upe/retarget/joint_map.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

enum class MapSignal : std::uint8_t { none = 0, structure, geometry, name, override_ };

[[nodiscard]] inline const char* map_signal_name(MapSignal s) {
  switch (s) {
    case MapSignal::structure:
      return "structure";
    case MapSignal::geometry:
      return "geometry";
    case MapSignal::name:
      return "name";
    case MapSignal::override_:
      return "override";
    default:
      return "none";
  }
}

struct HumanoidHelperJoint {
  int joint = -1;
  const char* kind = "";  // "extra root", "ik", "twist", "prop", "end site", "outside the body"
};

struct HumanoidMapReport {
  MapSignal signal[kAnchorJointCount] = {};  // which signal decided each anchor joint (none: unmapped)
  std::vector<HumanoidHelperJoint> helpers;  // joints recognised as helpers and left unmapped
  glm::vec3 forward{0.0f};                   // the facing found (horizontal, unit; zero if none)
  bool sides_from_names = false;             // geometry gave no clear left/right
};

namespace detail {
namespace hmap {

[[nodiscard]] inline bool has_token(const std::vector<std::string>& t, std::initializer_list<const char*> words) {
  for (const std::string& w : t)
    for (const char* x : words)
      if (w == x) return true;
  return false;
}

// Helper kind from the name alone, or nullptr.
[[nodiscard]] inline const char* helper_kind_by_name(std::string_view name) {
  const std::size_t cut = name.find_last_of(":|");
  if (cut != std::string_view::npos) name = name.substr(cut + 1);
  const std::vector<std::string> t = name_tokens(name);
  if (has_token(t, {"ik", "pole", "target", "ctrl", "control"})) return "ik";
  if (has_token(t, {"twist", "roll"})) return "twist";
  if (has_token(t, {"socket", "prop", "weapon", "attach", "attachment"})) return "prop";
  return nullptr;
}

[[nodiscard]] inline bool named_end(std::string_view name) {
  const std::vector<std::string> t = name_tokens(name);
  return !t.empty() && (t.back() == "end" || t.back() == "nub" || t.back() == "top");
}

}  // namespace hmap

[[nodiscard]] inline Status map_humanoid_unguarded(const Skeleton& s, Span<const glm::vec3> world_rest,
                                                   Span<const JointNameOverride> overrides, JointMap& out,
                                                   HumanoidMapReport* report) {
  using glm::vec3;
  const int n = s.joint_count();
  if (n == 0) return Status::error(ErrorCode::invalid_argument, "map_humanoid: the skeleton is empty");
  if (const Status st = validate_skeleton(s); !st) return Status::error(st.code(), "map_humanoid: %s", st.message());
  if (world_rest.size() != static_cast<std::size_t>(n))
    return Status::error(ErrorCode::size_mismatch,
                         "map_humanoid: %zu world positions given, the skeleton has %d joints", world_rest.size(), n);
  for (int j = 0; j < n; ++j) {
    const vec3& p = world_rest[static_cast<std::size_t>(j)];
    if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)))
      return Status::error(ErrorCode::non_finite, "map_humanoid: world position of joint %d ('%s') is not finite", j,
                           s.names[static_cast<std::size_t>(j)].c_str());
  }
  const auto U = [](int j) { return static_cast<std::size_t>(j); };
  const auto P = [&](int j) -> const vec3& { return world_rest[static_cast<std::size_t>(j)]; };
  const auto parent = [&](int j) { return s.parents[U(j)]; };
  HumanoidMapReport rep;
  std::vector<std::vector<int>> kids(U(n));
  for (int j = 0; j < n; ++j)
    if (parent(j) >= 0) kids[U(parent(j))].push_back(j);

  // 1. Helpers by root and name.
  std::vector<const char*> helper(U(n), nullptr);
  std::vector<int> subtree_size(U(n), 1);
  for (int j = n - 1; j > 0; --j)
    if (parent(j) >= 0) subtree_size[U(parent(j))] += subtree_size[U(j)];
  int main_root = 0;
  for (int j = 0; j < n; ++j)
    if (parent(j) < 0 && subtree_size[U(j)] > subtree_size[U(main_root)]) main_root = j;
  std::vector<int> root_of(U(n));
  for (int j = 0; j < n; ++j) root_of[U(j)] = parent(j) < 0 ? j : root_of[U(parent(j))];
  for (int j = 0; j < n; ++j) {
    if (root_of[U(j)] != main_root) {
      helper[U(j)] = "extra root";
      continue;
    }
    if (const char* k = hmap::helper_kind_by_name(s.names[U(j)])) helper[U(j)] = k;
    if (parent(j) >= 0 && helper[U(parent(j))] != nullptr) helper[U(j)] = helper[U(parent(j))];
  }
  float ymin = 1e30f, ymax = -1e30f;
  for (int j = 0; j < n; ++j)
    if (!helper[U(j)]) {
      ymin = std::min(ymin, P(j).y);
      ymax = std::max(ymax, P(j).y);
    }
  const float H = ymax - ymin;
  if (!(H > 0.0f)) return Status::error(ErrorCode::bad_skeleton, "map_humanoid: the skeleton has no vertical extent");
  const float eps = 0.004f * H;
  const auto dist = [&](int a, int b) { return glm::length(P(a) - P(b)); };
  // End sites: leaves named as ends or at their parent's position.
  for (int j = 0; j < n; ++j)
    if (!helper[U(j)] && kids[U(j)].empty() && parent(j) >= 0 &&
        (hmap::named_end(s.names[U(j)]) || dist(j, parent(j)) < eps))
      helper[U(j)] = "end site";
  const auto body_kids = [&](int j) {
    std::vector<int> k;
    for (int c : kids[U(j)])
      if (!helper[U(c)]) k.push_back(c);
    return k;
  };
  // Subtree extents (body joints only), children after parents in index order.
  std::vector<float> sub_min(U(n)), sub_max(U(n)), sub_len(U(n), 0.0f);
  std::vector<int> deep_leaf(U(n));
  for (int j = 0; j < n; ++j) {
    sub_min[U(j)] = sub_max[U(j)] = P(j).y;
    deep_leaf[U(j)] = j;
  }
  for (int j = n - 1; j >= 0; --j) {
    if (helper[U(j)]) continue;
    for (int c : body_kids(j)) {
      sub_min[U(j)] = std::min(sub_min[U(j)], sub_min[U(c)]);
      sub_max[U(j)] = std::max(sub_max[U(j)], sub_max[U(c)]);
      const float l = sub_len[U(c)] + dist(j, c);
      if (l > sub_len[U(j)]) {
        sub_len[U(j)] = l;
        deep_leaf[U(j)] = deep_leaf[U(c)];
      }
    }
  }

  // 2. Pelvis.
  int pelvis = -1, leg_a = -1, leg_b = -1, spine_child = -1;
  for (int j = 0; j < n && pelvis < 0; ++j) {
    if (helper[U(j)]) continue;
    std::vector<int> legs, ups;
    for (int c : body_kids(j)) {
      const float down = P(j).y - sub_min[U(c)], up = sub_max[U(c)] - P(j).y;
      if (down > 0.1f * H && down > up && sub_len[U(c)] + dist(j, c) > 0.15f * H) legs.push_back(c);
      if (up > 0.2f * H) ups.push_back(c);
    }
    if (legs.size() < 2 || ups.empty()) continue;
    std::sort(legs.begin(), legs.end(), [&](int a, int b) { return sub_min[U(a)] < sub_min[U(b)]; });
    pelvis = j;
    leg_a = legs[0];
    leg_b = legs[1];
    spine_child = ups[0];
    for (int c : ups)
      if (c != leg_a && c != leg_b && sub_max[U(c)] > sub_max[U(spine_child)]) spine_child = c;
  }
  if (pelvis < 0)
    return Status::error(ErrorCode::bad_skeleton,
                         "map_humanoid: not a biped: no joint where two legs go down and a spine goes up");
  // Joints outside the pelvis subtree that are not its ancestors: helpers (IK
  // targets and poles on the armature root), unless used below.
  std::vector<char> in_pelvis(U(n), 0), ancestor(U(n), 0);
  for (int j = 0; j < n; ++j) in_pelvis[U(j)] = j == pelvis || (parent(j) >= 0 && in_pelvis[U(parent(j))]);
  for (int a = parent(pelvis); a >= 0; a = parent(a)) ancestor[U(a)] = 1;
  std::vector<char> outside(U(n), 0);
  for (int j = 0; j < n; ++j) outside[U(j)] = !in_pelvis[U(j)] && !ancestor[U(j)] && !helper[U(j)];

  // Path from joint c to its deepest leaf.
  const auto path_down = [&](int c) {
    std::vector<int> p{c};
    while (true) {
      const int j = p.back();
      int best = -1;
      float best_len = -1.0f;
      for (int k : body_kids(j))
        if (sub_len[U(k)] + dist(j, k) > best_len) {
          best_len = sub_len[U(k)] + dist(j, k);
          best = k;
        }
      if (best < 0) break;
      p.push_back(best);
    }
    return p;
  };

  // 4. Legs.
  struct Leg {
    int hip = -1, knee = -1, ankle = -1, toe = -1, tip = -1;
    bool detached_ankle = false;
  } legs[2];
  std::vector<char> used_outside(U(n), 0);
  for (int li = 0; li < 2; ++li) {
    Leg& L = legs[li];
    std::vector<int> p = path_down(li == 0 ? leg_a : leg_b);
    // The foot's end site (if any) gives the toe direction.
    L.tip = p.back();
    for (int k : kids[U(p.back())])
      if (helper[U(k)] && std::string_view(helper[U(k)]) == "end site") L.tip = k;
    if (p.size() >= 3) {
      std::size_t best = 0;
      float best_len = -1.0f;
      for (std::size_t i = 0; i + 2 < p.size(); ++i) {
        const float l = dist(p[i], p[i + 1]) + dist(p[i + 1], p[i + 2]);
        if (l > best_len + 1e-6f * H) {
          best_len = l;
          best = i;
        }
      }
      L.hip = p[best];
      L.knee = p[best + 1];
      L.ankle = p[best + 2];
      if (best + 3 < p.size()) L.toe = p[best + 3];
    } else if (p.size() == 2) {
      L.hip = p[0];
      L.knee = p[1];
      // A detached foot: a joint outside the body below this knee, near the ground.
      const float thigh = dist(p[0], p[1]);
      int best = -1;
      float best_d = 1e30f;
      for (int j = 0; j < n; ++j) {
        if (!outside[U(j)] || used_outside[U(j)]) continue;
        const vec3 d = P(j) - P(L.knee);
        const float horiz = std::sqrt(d.x * d.x + d.z * d.z);
        if (P(j).y > ymin + 0.15f * H || -d.y < 0.5f * thigh || -d.y > 1.6f * thigh || horiz > 0.5f * thigh) continue;
        if (horiz < best_d) {
          best_d = horiz;
          best = j;
        }
      }
      if (best >= 0) {
        L.ankle = best;
        L.detached_ankle = true;
        L.tip = best;
        used_outside[U(best)] = 1;
        for (int k : kids[U(best)])
          if (!helper[U(k)]) {
            L.toe = k;
            L.tip = k;
          }
      }
    }
  }

  // 3. Not a biped: two more limbs on the ground, or a horizontal spine.
  {
    std::vector<char> in_leg(U(n), 0);
    for (int j = 0; j < n; ++j) in_leg[U(j)] = j == leg_a || j == leg_b || (parent(j) >= 0 && in_leg[U(parent(j))]);
    int ground = 0;
    std::vector<int> ground_branch;
    for (int j = 0; j < n; ++j) {
      if (helper[U(j)] || !in_pelvis[U(j)] || in_leg[U(j)] || !body_kids(j).empty()) continue;
      if (P(j).y > ymin + 0.12f * H) continue;
      // Count distinct limbs: the leaf's highest ancestor below the pelvis's spine chain.
      int a = j;
      while (parent(a) >= 0 && parent(a) != pelvis && body_kids(parent(a)).size() < 2) a = parent(a);
      if (std::find(ground_branch.begin(), ground_branch.end(), a) == ground_branch.end()) {
        ground_branch.push_back(a);
        ++ground;
      }
    }
    if (ground >= 2)
      return Status::error(
          ErrorCode::bad_skeleton,
          "map_humanoid: not a biped: four limbs reach the ground (the two legs from '%s' and %d more)",
          s.names[U(pelvis)].c_str(), ground);
  }

  // Lateral axis from the hips, forward from toes and knees.
  vec3 lateral = P(leg_a) - P(leg_b);
  if (legs[0].hip >= 0 && legs[1].hip >= 0) lateral = P(legs[0].hip) - P(legs[1].hip);
  lateral.y = 0.0f;
  vec3 fwd(0.0f);
  for (const Leg& L : legs) {
    if (L.ankle >= 0 && L.tip >= 0 && L.tip != L.ankle) {
      vec3 d = P(L.tip) - P(L.ankle);
      d.y = 0.0f;
      if (glm::length(d) > eps) fwd += glm::normalize(d);
    }
    if (L.hip >= 0 && L.knee >= 0 && L.ankle >= 0) {
      const vec3 a = P(L.hip), b = P(L.ankle), k = P(L.knee);
      const vec3 ab = b - a;
      const float t = glm::dot(k - a, ab) / std::max(glm::dot(ab, ab), 1e-12f);
      vec3 off = k - (a + t * ab);
      off.y = 0.0f;
      fwd += off / std::max(glm::length(ab), 1e-6f) * 2.0f;
    }
  }
  const float lat_len = glm::length(lateral);
  if (lat_len > 0.0f) fwd -= lateral * (glm::dot(fwd, lateral) / (lat_len * lat_len));
  const vec3 up(0.0f, 1.0f, 0.0f);
  vec3 left_dir = glm::cross(up, fwd);
  const bool geometric_sides = glm::length(fwd) > 0.05f && lat_len > eps;
  if (geometric_sides) {
    rep.forward = glm::normalize(fwd);
    left_dir = glm::normalize(left_dir);
  }
  // Name side of a subtree: the sum of parsed sides.
  const auto name_side = [&](int c) {
    int sum = 0;
    for (int j = c; j < n; ++j) {
      int a = j;
      while (a >= 0 && a != c) a = parent(a);
      if (a == c) sum += parse_joint_name(s.names[U(j)]).side;
    }
    return sum;
  };
  bool names_used = false;
  // Returns true when branch a is the left one of (a, b).
  const auto a_is_left = [&](int a, int b, const vec3& pa, const vec3& pb) {
    const float g = geometric_sides ? glm::dot(pa - pb, left_dir) : 0.0f;
    if (std::abs(g) > eps) return g > 0.0f;
    names_used = true;
    const int na = name_side(a), nb = name_side(b);
    if (na != nb) return na > nb;
    return pa.x > pb.x;
  };
  JointMap m;
  MapSignal* sig = rep.signal;
  const auto set = [&](const char* anchor, int j, MapSignal why) {
    const int a = anchor_joint_index(anchor);
    if (a < 0 || j < 0) return;
    m.joint[a] = j;
    sig[a] = why;
  };
  set("pelvis", pelvis, MapSignal::structure);
  {
    const bool a_left =
        a_is_left(leg_a, leg_b, P(legs[0].hip >= 0 ? legs[0].hip : leg_a), P(legs[1].hip >= 0 ? legs[1].hip : leg_b));
    const MapSignal side_sig = names_used ? MapSignal::name : MapSignal::geometry;
    for (int li = 0; li < 2; ++li) {
      const Leg& L = legs[li];
      const std::string pre = (li == 0) == a_left ? "left_" : "right_";
      set((pre + "hip").c_str(), L.hip, side_sig);
      set((pre + "knee").c_str(), L.knee, side_sig);
      set((pre + "ankle").c_str(), L.ankle, L.detached_ankle ? MapSignal::geometry : side_sig);
      set((pre + "foot").c_str(), L.toe, side_sig);
    }
  }

  // 5. Spine up to the arms' split.
  int split = -1, arm_a = -1, arm_b = -1, neck_child = -1;
  std::vector<int> chain;  // pelvis (exclusive) .. split (inclusive)
  for (int cur = spine_child; cur >= 0;) {
    chain.push_back(cur);
    const std::vector<int> k = body_kids(cur);
    if (k.empty()) break;
    if (k.size() >= 3) {
      // The most laterally opposite pair of long branches.
      float best = 0.0f;
      for (std::size_t i = 0; i < k.size(); ++i)
        for (std::size_t q = i + 1; q < k.size(); ++q) {
          const int a = k[i], b = k[q];
          if (sub_len[U(a)] + dist(cur, a) < 0.15f * H || sub_len[U(b)] + dist(cur, b) < 0.15f * H) continue;
          // The branch's upper arm (two joints in), not the hand: hands may hang or cross.
          const std::vector<int> pa = path_down(a), pb = path_down(b);
          const vec3 da = P(pa[std::min<std::size_t>(2, pa.size() - 1)]) - P(cur);
          const vec3 db = P(pb[std::min<std::size_t>(2, pb.size() - 1)]) - P(cur);
          const float la = glm::length(da), lb = glm::length(db);
          if (la <= 0.0f || lb <= 0.0f || lat_len <= 0.0f) continue;
          const float sa = glm::dot(da, lateral) / (la * lat_len), sb = glm::dot(db, lateral) / (lb * lat_len);
          if (sa * sb < 0.0f && std::abs(sa) > 0.25f && std::abs(sb) > 0.25f && -sa * sb > best) {
            best = -sa * sb;
            arm_a = a;
            arm_b = b;
          }
        }
      if (arm_a >= 0) {
        split = cur;
        for (int c : k)
          if (c != arm_a && c != arm_b && (neck_child < 0 || sub_max[U(c)] > sub_max[U(neck_child)])) neck_child = c;
        break;
      }
    }
    int next = k[0];
    for (int c : k)
      if (sub_max[U(c)] > sub_max[U(next)]) next = c;
    cur = next;
  }
  // Spine direction check (a quadruped's back runs horizontally).
  {
    const int top = split >= 0 ? split : chain.back();
    const vec3 d = P(top) - P(pelvis);
    if (std::sqrt(d.x * d.x + d.z * d.z) > std::abs(d.y) || d.y <= 0.0f)
      return Status::error(ErrorCode::bad_skeleton,
                           "map_humanoid: not a biped: the spine from '%s' to '%s' runs horizontally, not up",
                           s.names[U(pelvis)].c_str(), s.names[U(top)].c_str());
  }
  if (split < 0)
    return Status::error(ErrorCode::unknown_joint,
                         "map_humanoid: no arms: no joint above the pelvis '%s' where two lateral chains leave "
                         "(unmapped: neck, head, shoulders, elbows, wrists; add overrides)",
                         s.names[U(pelvis)].c_str());
  {
    std::vector<int> sp;
    for (int j : chain)
      if (P(j).y > P(pelvis).y + 0.01f * H && dist(j, parent(j)) > eps) sp.push_back(j);
    if (!sp.empty()) {
      set("spine1", sp.front(), MapSignal::structure);
      if (sp.size() >= 2) set("spine3", sp.back(), MapSignal::structure);
      if (sp.size() >= 3) set("spine2", sp[sp.size() / 2], MapSignal::structure);
    }
  }
  // Head chain.
  if (neck_child >= 0) {
    std::vector<int> hc{neck_child};
    while (body_kids(hc.back()).size() == 1) hc.push_back(body_kids(hc.back())[0]);
    std::vector<int> h;
    for (int j : hc)
      if (dist(j, parent(j)) > eps || j == hc.back()) h.push_back(j);
    int head_i = static_cast<int>(h.size()) - 1;
    // A bare leaf atop three or more joints is the top of the head (an end site named otherwise).
    if (h.size() >= 3 && kids[U(h.back())].empty()) --head_i;
    MapSignal hs = MapSignal::structure;
    for (int i = 1; i < static_cast<int>(h.size()); ++i)
      if (parse_joint_name(s.names[U(h[U(i)])]).key == "head" && i != head_i) {
        head_i = i;
        hs = MapSignal::name;
      }
    set("head", h[U(head_i)], hs);
    if (head_i >= 1) set("neck", h[U(head_i - 1)], hs);
  }

  // 6. Arms.
  struct Arm {
    int collar = -1, shoulder = -1, elbow = -1, wrist = -1;
    std::vector<int> finger_roots;
  } arms[2];
  for (int ai = 0; ai < 2; ++ai) {
    Arm& A = arms[ai];
    const std::vector<int> p = path_down(ai == 0 ? arm_a : arm_b);
    std::size_t wi = p.size() - 1;
    for (std::size_t i = 1; i < p.size(); ++i) {
      const std::vector<int> k = body_kids(p[i]);
      if (k.size() < 2) continue;
      float far = 0.0f;
      for (int c : k) far = std::max(far, dist(c, p[i]));
      if (far < 0.6f * dist(p[i], p[i - 1])) {
        wi = i;  // the fingers fan out from this joint
        A.finger_roots = k;
      } else if (i + 1 < p.size()) {
        // Palm bones from the forearm: the fan joints share the wrist position.
        std::vector<int> fan;
        for (int c : k)
          if (dist(c, p[i + 1]) < 0.02f * H) fan.push_back(c);
        vec3 centre(0.0f);
        for (int c : fan) centre += P(deep_leaf[U(c)]);
        centre /= static_cast<float>(fan.size());
        int best = p[i + 1];
        for (int c : fan)
          if (glm::length(P(deep_leaf[U(c)]) - centre) < glm::length(P(deep_leaf[U(best)]) - centre) - eps) best = c;
        wi = i + 1;
        A.wrist = best;
        for (int c : k)
          if (c != best) A.finger_roots.push_back(c);
        for (int c : body_kids(best)) A.finger_roots.push_back(c);
      }
      break;
    }
    if (A.wrist < 0) A.wrist = p[wi];
    if (wi >= 1) A.elbow = p[wi - 1];
    if (wi >= 2) A.shoulder = p[wi - 2];
    if (wi >= 3) A.collar = p[wi - 3];
  }
  {
    const int sa = arms[0].shoulder >= 0 ? arms[0].shoulder : arm_a;
    const int sb = arms[1].shoulder >= 0 ? arms[1].shoulder : arm_b;
    names_used = false;
    const bool a_left = a_is_left(arm_a, arm_b, P(sa), P(sb));
    const MapSignal side_sig = names_used ? MapSignal::name : MapSignal::geometry;
    if (names_used) rep.sides_from_names = true;
    for (int ai = 0; ai < 2; ++ai) {
      const Arm& A = arms[ai];
      const std::string pre = (ai == 0) == a_left ? "left_" : "right_";
      set((pre + "collar").c_str(), A.collar, side_sig);
      set((pre + "shoulder").c_str(), A.shoulder, side_sig);
      set((pre + "elbow").c_str(), A.elbow, side_sig);
      set((pre + "wrist").c_str(), A.wrist, side_sig);
      // 8. Fingers.
      if (A.wrist < 0 || A.elbow < 0) continue;
      const vec3 axis = glm::normalize(P(A.wrist) - P(A.elbow) + vec3(1e-9f));
      struct Finger {
        std::vector<int> joints;
        vec3 dir;
        float angle;
      };
      std::vector<Finger> fs;
      for (int r : A.finger_roots) {
        Finger f;
        f.joints = path_down(r);
        int tip = f.joints.back();
        for (int k : kids[U(tip)])
          if (helper[U(k)] && std::string_view(helper[U(k)]) == "end site") tip = k;
        // Zero-length joints (a base at the wrist) are dropped when more follow.
        std::vector<int> kept;
        vec3 prev = P(A.wrist);
        for (std::size_t i = 0; i < f.joints.size(); ++i) {
          if (glm::length(P(f.joints[i]) - prev) > eps || i + 1 == f.joints.size()) kept.push_back(f.joints[i]);
          prev = P(f.joints[i]);
        }
        if (kept.size() >= 4) kept.erase(kept.begin());
        f.joints = kept;
        const vec3 d = P(tip) - P(A.wrist);
        if (glm::length(d) < eps) continue;
        f.dir = glm::normalize(d);
        f.angle = std::acos(std::max(-1.0f, std::min(1.0f, glm::dot(f.dir, axis))));
        fs.push_back(f);
      }
      if (fs.size() >= 4) {
        std::size_t ti = 0;
        for (std::size_t i = 1; i < fs.size(); ++i)
          if (fs[i].angle > fs[ti].angle) ti = i;
        // Across the hand, from the thumb's side: the chains' centroids.
        vec3 across = fs[ti].dir - axis * glm::dot(fs[ti].dir, axis);
        const auto centroid = [&](const Finger& f) {
          vec3 c(0.0f);
          for (int j : f.joints) c += P(j);
          return c / static_cast<float>(f.joints.size());
        };
        std::vector<std::size_t> order;
        for (std::size_t i = 0; i < fs.size(); ++i)
          if (i != ti) order.push_back(i);
        std::sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
          return glm::dot(centroid(fs[x]), across) > glm::dot(centroid(fs[y]), across);
        });
        static const char* kOrder[] = {"index", "middle", "ring", "pinky"};
        const auto put = [&](const Finger& f, const char* word) {
          for (std::size_t k = 0; k < f.joints.size() && k < 3; ++k)
            set((pre + word + std::to_string(k + 1)).c_str(), f.joints[k], MapSignal::geometry);
        };
        put(fs[ti], "thumb");
        for (std::size_t i = 0; i < order.size() && i < 4; ++i) put(fs[order[i]], kOrder[i]);
      }
    }
  }
  // Name rules fill finger joints left open (inside that side's hand only).
  {
    std::vector<char> mapped(U(n), 0);
    for (int j : m.joint)
      if (j >= 0) mapped[U(j)] = 1;
    for (int a = anchor_index(kFirstFingerJoint); a < kAnchorJointCount; ++a) {
      if (m.joint[a] >= 0) continue;
      const std::string an = kAnchorJointNames[a];
      const bool left = an.compare(0, 5, "left_") == 0;
      const std::string key = an.substr(left ? 5 : 6);
      const int wrist = m[left ? AnchorJoint::left_wrist : AnchorJoint::right_wrist];
      if (wrist < 0) continue;
      for (int j = 0; j < n; ++j) {
        if (mapped[U(j)] || helper[U(j)]) continue;
        const ParsedJointName pn = parse_joint_name(s.names[U(j)]);
        const bool k1 = key.back() == '1' && pn.key == key.substr(0, key.size() - 1);
        if (pn.key != key && !k1) continue;
        int x = j;
        while (x >= 0 && x != wrist && x != parent(wrist)) x = parent(x);
        if (x < 0) continue;
        m.joint[a] = j;
        sig[a] = MapSignal::name;
        mapped[U(j)] = 1;
        break;
      }
    }
  }

  // 9. Overrides.
  for (const JointNameOverride& o : overrides) {
    const int a = anchor_joint_index(o.anchor_joint);
    if (a < 0)
      return Status::error(ErrorCode::unknown_joint, "map_humanoid override: '%.*s' is not an anchor joint",
                           static_cast<int>(o.anchor_joint.size()), o.anchor_joint.data());
    if (o.skeleton_joint.empty()) {
      m.joint[a] = -1;
      sig[a] = MapSignal::override_;
      continue;
    }
    const int j = s.find(o.skeleton_joint);
    if (j < 0)
      return Status::error(ErrorCode::unknown_joint,
                           "map_humanoid override %s -> '%.*s': the skeleton has no such joint", kAnchorJointNames[a],
                           static_cast<int>(o.skeleton_joint.size()), o.skeleton_joint.data());
    // An overridden joint moves: unmap it elsewhere.
    for (int b = 0; b < kAnchorJointCount; ++b)
      if (m.joint[b] == j && sig[b] != MapSignal::override_) {
        m.joint[b] = -1;
        sig[b] = MapSignal::none;
      }
    m.joint[a] = j;
    sig[a] = MapSignal::override_;
  }
  for (int a = 0; a < kAnchorJointCount; ++a)
    for (int b = a + 1; b < kAnchorJointCount; ++b)
      if (m.joint[a] >= 0 && m.joint[a] == m.joint[b])
        return Status::error(ErrorCode::invalid_argument,
                             "map_humanoid: skeleton joint '%s' is mapped to both %s and %s",
                             s.names[U(m.joint[a])].c_str(), kAnchorJointNames[a], kAnchorJointNames[b]);
  std::string missing;
  int n_missing = 0;
  for (int a = 0; a < kAnchorJointCount; ++a) {
    if (m.joint[a] < 0) sig[a] = MapSignal::none;
    if (anchor_joint_required(a) && m.joint[a] < 0) {
      missing += (n_missing++ ? ", " : "");
      missing += kAnchorJointNames[a];
    }
  }
  if (n_missing > 0)
    return Status::error(ErrorCode::unknown_joint, "map_humanoid: %d required joints not found: %s (add overrides)",
                         n_missing, missing.c_str());
  // Helpers for the report: named/structural ones plus unused joints outside the body.
  std::vector<char> mapped(U(n), 0);
  for (int j : m.joint)
    if (j >= 0) mapped[U(j)] = 1;
  for (int j = 0; j < n; ++j) {
    if (mapped[U(j)]) continue;
    if (helper[U(j)])
      rep.helpers.push_back({j, helper[U(j)]});
    else if (outside[U(j)])
      rep.helpers.push_back({j, "outside the body"});
    else if (ancestor[U(j)])
      rep.helpers.push_back({j, "armature root"});
  }
  out = m;
  if (report != nullptr) *report = std::move(rep);
  return Status::ok();
}

}  // namespace detail

// Maps `s` as a humanoid (see the file comment). `world_rest`: one world
// position per joint of a representative pose. On success `out` (and
// `report`, when given) are written; on error neither is touched.
[[nodiscard]] inline Status map_humanoid(const Skeleton& s, Span<const glm::vec3> world_rest,
                                         Span<const JointNameOverride> overrides, JointMap& out,
                                         HumanoidMapReport* report = nullptr) {
  return detail::catch_allocation_failure("map_humanoid", [&]() -> Status {
    return detail::map_humanoid_unguarded(s, world_rest, overrides, out, report);
  });
}

}  // namespace upe
