// glTF character modules converted to the character's skin: a module's SKEL is
// the skin's bind pose in identity-rest form; a skin is matched to a module by
// names and bind positions (from the inverse bind matrices the caller reads),
// and the module's per-frame decode is turned into the skin's local rotations
// (and translations where needed). create() allocates; to_skin() does not.
// Contract: training/MODULE_CONTRACT.md section 3.1
// Forms, matching and conversion rules: docs/RUNTIME.md, "retarget/gltf_module.hpp".
#pragma once

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/retarget/model.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"
#include "upe/weights/weights_file.hpp"

namespace upe {

// The KVAL entries of a bind-form module (one per SKEL joint).
struct GltfBindForm {
  std::vector<std::string> nodes;         // glTF node name, "" for a synthesised tip
  std::vector<glm::quat> bind_rotations;  // bind world rotation B (unit)

  // Reads gltf.nodes and gltf.bind_rotations of `f` for a SKEL of `joint_count` joints.
  [[nodiscard]] static Status read(const WeightsFile& f, int joint_count, GltfBindForm& out) {
    if (!f.has_value("gltf.rest") || f.value("gltf.rest") != "bind")
      return Status::error(ErrorCode::incompatible_model, "module '%.*s' is not a glTF bind-pose module (gltf.rest)",
                           static_cast<int>(f.skeleton_name().size()), f.skeleton_name().data());
    for (const char* k : {"gltf.nodes", "gltf.bind_rotations"})
      if (!f.has_value(k)) return Status::error(ErrorCode::missing_tensor, "key/value '%s' is missing", k);
    GltfBindForm b;
    UPE_TRY(parse_strings(f.value("gltf.nodes"), b.nodes));
    UPE_TRY(parse_quats(f.value("gltf.bind_rotations"), b.bind_rotations));
    if (b.nodes.size() != static_cast<std::size_t>(joint_count) ||
        b.bind_rotations.size() != static_cast<std::size_t>(joint_count))
      return Status::error(ErrorCode::shape_mismatch,
                           "gltf.nodes has %zu names and gltf.bind_rotations %zu rotations, SKEL has %d joints",
                           b.nodes.size(), b.bind_rotations.size(), joint_count);
    out = std::move(b);
    return Status::ok();
  }

 private:
  struct Cursor {
    std::string_view s;
    std::size_t i = 0;
    void ws() {
      while (i < s.size() && (s[i] == ' ' || s[i] == '\n' || s[i] == '\t' || s[i] == '\r')) ++i;
    }
    bool eat(char c) {
      ws();
      if (i < s.size() && s[i] == c) {
        ++i;
        return true;
      }
      return false;
    }
    [[nodiscard]] Status fail(const char* what) const {
      return Status::error(ErrorCode::parse_error, "glTF key/value: %s at character %zu", what, i);
    }
  };
  // A JSON list of strings (escapes \" \\ \/ and \uXXXX below 0x80).
  [[nodiscard]] static Status parse_strings(std::string_view text, std::vector<std::string>& out) {
    Cursor c{text};
    out.clear();
    if (!c.eat('[')) return c.fail("expected '['");
    if (c.eat(']')) return Status::ok();
    do {
      if (!c.eat('"')) return c.fail("expected a string");
      std::string v;
      while (c.i < c.s.size() && c.s[c.i] != '"') {
        char ch = c.s[c.i++];
        if (ch == '\\') {
          if (c.i >= c.s.size()) return c.fail("unterminated escape");
          const char e = c.s[c.i++];
          if (e == 'u') {
            unsigned code = 0;
            if (c.i + 4 > c.s.size()) return c.fail("short \\u escape");
            const auto r = std::from_chars(c.s.data() + c.i, c.s.data() + c.i + 4, code, 16);
            if (r.ec != std::errc() || r.ptr != c.s.data() + c.i + 4 || code >= 0x80)
              return c.fail("unsupported \\u escape");
            c.i += 4;
            ch = static_cast<char>(code);
          } else if (e == '"' || e == '\\' || e == '/') {
            ch = e;
          } else {
            return c.fail("unsupported escape");
          }
        }
        v.push_back(ch);
      }
      if (!c.eat('"')) return c.fail("unterminated string");
      out.push_back(std::move(v));
    } while (c.eat(','));
    if (!c.eat(']')) return c.fail("expected ']'");
    return Status::ok();
  }
  // A JSON list of [w, x, y, z] lists; each normalised (error when not near unit).
  [[nodiscard]] static Status parse_quats(std::string_view text, std::vector<glm::quat>& out) {
    Cursor c{text};
    out.clear();
    if (!c.eat('[')) return c.fail("expected '['");
    if (c.eat(']')) return Status::ok();
    do {
      if (!c.eat('[')) return c.fail("expected '[' of a quaternion");
      float v[4] = {0, 0, 0, 0};
      for (int k = 0; k < 4; ++k) {
        if (k > 0 && !c.eat(',')) return c.fail("expected ','");
        c.ws();
        const auto r = std::from_chars(c.s.data() + c.i, c.s.data() + c.s.size(), v[k]);
        if (r.ec != std::errc() || !std::isfinite(v[k])) return c.fail("expected a finite number");
        c.i = static_cast<std::size_t>(r.ptr - c.s.data());
      }
      if (!c.eat(']')) return c.fail("expected ']' of a quaternion");
      const glm::quat q(v[0], v[1], v[2], v[3]);
      const float n = glm::length(q);
      if (!(std::abs(n - 1.0f) < 1e-3f)) return c.fail("a bind rotation is not a unit quaternion");
      out.push_back(q / n);
    } while (c.eat(','));
    if (!c.eat(']')) return c.fail("expected ']'");
    return Status::ok();
  }
};

// The skin's bind pose, per skin joint, in the skin skeleton's world (glTF
// world: W_j = M IBM_j^-1, M = the world matrix of the first root joint's
// non-joint ancestors; scale divided out of the rotation). Both optional:
// without positions the node rest positions (FK of the skin skeleton) are
// compared (a character whose node rest is not its bind pose then does not
// match); without rotations the module's gltf.bind_rotations are used.
struct GltfSkinBind {
  Span<const glm::vec3> positions;
  Span<const glm::quat> rotations;
};

struct GltfModuleOptions {
  // A mapped joint's bind position may differ from the SKEL's by this x height.
  float position_tolerance = 2e-3f;
  // A joint whose node rest translation differs from its bind offset by more
  // than this x height gets its local translation animated.
  float translation_tolerance = 1e-5f;
};

// Why a module fits a skin or not (not an error: another rig).
struct GltfModuleMatch {
  bool matches = false;
  std::string why;                  // the first reason it does not
  int mapped = 0;                   // skin joints driven by a SKEL joint
  int helpers = 0;                  // skin joints not in gltf.nodes (kept at rest relative to their parent)
  int reparented = 0;               // mapped joints whose skin parent is not their SKEL parent's node
  int tips = 0;                     // synthesised SKEL tips (no node)
  int translated = 0;               // skin joints whose local translation is animated
  float height = 0.0f;              // the character's bind height (m), from the SKEL
  float worst_position = 0.0f;      // worst bind position difference, x height
  float worst_rotation_deg = 0.0f;  // worst module vs skin bind rotation (when the skin's are given)
};

class GltfModuleMap;

// Per-caller buffers of GltfModuleMap::to_skin.
struct GltfModuleScratch {
  std::vector<glm::vec3> skel_pos, skin_pos;
  std::vector<glm::quat> skel_rot, skin_rot;
};

class GltfModuleMap {
 public:
  // `skin`: the character's skin skeleton (node rest TRS form); `bind`: its bind
  // pose (see GltfSkinBind). Errors: inputs that are not what they claim (not a
  // bind-form module, sizes). A module that does not fit the skin is not an
  // error: match.matches = false with the reason, and `out` is left unusable.
  [[nodiscard]] static Status create(const TopologyModel& module, const GltfBindForm& form, const Skeleton& skin,
                                     GltfSkinBind bind, const GltfModuleOptions& options, GltfModuleMap& out,
                                     GltfModuleMatch& match) {
    match = GltfModuleMatch();
    if (!module.gltf_bind_form())
      return Status::error(ErrorCode::incompatible_model, "module '%s' is not a glTF bind-pose module",
                           module.name().c_str());
    const Skeleton& sk = module.skeleton();
    const std::size_t Js = static_cast<std::size_t>(sk.joint_count());
    const std::size_t J = static_cast<std::size_t>(skin.joint_count());
    if (form.nodes.size() != Js || form.bind_rotations.size() != Js)
      return Status::error(ErrorCode::shape_mismatch,
                           "module '%s': gltf.nodes / bind rotations for %zu / %zu joints, SKEL has %zu",
                           module.name().c_str(), form.nodes.size(), form.bind_rotations.size(), Js);
    UPE_TRY(validate_skeleton(skin));
    if ((!bind.positions.empty() && bind.positions.size() != J) ||
        (!bind.rotations.empty() && bind.rotations.size() != J))
      return Status::error(ErrorCode::size_mismatch, "skin bind pose: %zu positions / %zu rotations for %zu joints",
                           bind.positions.size(), bind.rotations.size(), J);
    GltfModuleMap m;
    m.module_ = &module;
    m.skel_of_.assign(J, -1);
    m.skin_of_.assign(Js, -1);
    m.translated_.assign(J, 0);
    m.bind_.resize(J);
    // SKEL bind pose: FK of the identity rest.
    std::vector<glm::vec3> sp(Js), rp(J);
    std::vector<glm::quat> srot(Js), rrot(J);
    {
      std::vector<glm::quat> id(Js, glm::quat(1, 0, 0, 0));
      FkJob fk{&sk, 1, id, {}, {}, sp, {}};
      UPE_TRY(fk.run());
      FkJob fr{&skin, 1, skin.rest_rotations, {}, {}, rp, rrot};
      UPE_TRY(fr.run());
    }
    float lo = 1e30f, hi = -1e30f;
    for (std::size_t s = 0; s < Js; ++s) {
      const std::string& n = form.nodes[s];
      if (n.empty()) {
        if (!module.is_end_site(static_cast<int>(s)))
          return Status::error(ErrorCode::bad_section,
                               "module '%s': SKEL joint '%s' has no glTF node but is not an End Site",
                               module.name().c_str(), sk.names[s].c_str());
        ++match.tips;
        continue;
      }
      lo = std::min(lo, sp[s].y);
      hi = std::max(hi, sp[s].y);
      const int j = skin.find(n);
      if (j < 0) return no_match(match, "the skin has no joint '" + n + "' (module joint '" + sk.names[s] + "')");
      if (m.skel_of_[static_cast<std::size_t>(j)] >= 0)
        return Status::error(ErrorCode::bad_section, "module '%s': gltf.nodes names '%s' twice", module.name().c_str(),
                             n.c_str());
      m.skel_of_[static_cast<std::size_t>(j)] = static_cast<int>(s);
      m.skin_of_[s] = j;
      ++match.mapped;
    }
    match.height = hi - lo;
    if (!(match.height > 0.0f))
      return Status::error(ErrorCode::bad_section, "module '%s': SKEL has no height", module.name().c_str());
    const float h = match.height;
    // Bind geometry: positions relative to the height; rotations (reported).
    for (std::size_t j = 0; j < J; ++j) {
      const int s = m.skel_of_[j];
      if (s < 0) continue;
      const glm::vec3 p = bind.positions.empty() ? rp[j] : bind.positions[j];
      const float d = glm::length(p - sp[static_cast<std::size_t>(s)]) / h;
      match.worst_position = std::max(match.worst_position, d);
      if (!(d <= options.position_tolerance)) {
        char buf[200];
        std::snprintf(buf, sizeof(buf), "joint '%s' is %.4g m from the module's bind position (tolerance %.4g m)",
                      skin.names[j].c_str(), static_cast<double>(d * h),
                      static_cast<double>(options.position_tolerance * h));
        return no_match(match, buf);
      }
      const glm::quat bm = form.bind_rotations[static_cast<std::size_t>(s)];
      if (!bind.rotations.empty()) {
        const glm::quat bs = glm::normalize(bind.rotations[j]);
        const glm::quat e = glm::conjugate(bs) * bm;  // the angle from the vector part (exact near 0)
        const float v = std::min(1.0f, glm::length(glm::vec3(e.x, e.y, e.z)));
        match.worst_rotation_deg = std::max(match.worst_rotation_deg, 2.0f * std::asin(v) * 57.29578f);
        m.bind_[j] = bs;
      } else {
        m.bind_[j] = bm;
      }
    }
    // The module's root: joint 0, or below joint 0 through helpers only.
    const int root_s = 0;
    m.root_skin_ = m.skin_of_[static_cast<std::size_t>(root_s)];
    if (m.root_skin_ < 0)
      return Status::error(ErrorCode::bad_section, "module '%s': SKEL's root has no glTF node", module.name().c_str());
    for (int a = skin.parents[static_cast<std::size_t>(m.root_skin_)]; a >= 0;
         a = skin.parents[static_cast<std::size_t>(a)]) {
      if (m.skel_of_[static_cast<std::size_t>(a)] >= 0)
        return no_match(match, "the module's root '" + skin.names[static_cast<std::size_t>(m.root_skin_)] +
                                   "' is below the mapped joint '" + skin.names[static_cast<std::size_t>(a)] + "'");
      if (a == 0) break;
    }
    {
      int a = m.root_skin_;
      while (a > 0) a = skin.parents[static_cast<std::size_t>(a)];
      if (a != 0)
        return no_match(match, "the module's root '" + skin.names[static_cast<std::size_t>(m.root_skin_)] +
                                   "' is not in the tree of the skin's joint 0");
    }
    m.root_offset_ = rp[static_cast<std::size_t>(m.root_skin_)] - rp[0];
    // Which local translations are animated.
    for (std::size_t j = 0; j < J; ++j) {
      const int s = m.skel_of_[j];
      const int p = skin.parents[j];
      if (s < 0) {
        ++match.helpers;
        continue;
      }
      if (p < 0) continue;  // a root: its translation is the root translation (joint 0) or its world position
      const int sp_s = sk.parents[static_cast<std::size_t>(s)];
      const bool corresponds = sp_s >= 0 && m.skin_of_[static_cast<std::size_t>(sp_s)] == p;
      if (static_cast<int>(j) == m.root_skin_) continue;  // placed through joint 0 (rest offsets)
      if (!corresponds) {
        ++match.reparented;
        m.translated_[j] = 1;
        continue;
      }
      // Bind offset in the parent's bind frame against the node rest translation.
      const glm::vec3 pj = bind.positions.empty() ? rp[j] : bind.positions[j];
      const glm::vec3 pp =
          bind.positions.empty() ? rp[static_cast<std::size_t>(p)] : bind.positions[static_cast<std::size_t>(p)];
      const glm::vec3 t = glm::conjugate(m.bind_[static_cast<std::size_t>(p)]) * (pj - pp);
      if (glm::length(t - skin.rest_translations[j]) > options.translation_tolerance * h) m.translated_[j] = 1;
    }
    for (unsigned char t : m.translated_) match.translated += t;
    match.matches = true;
    m.skin_ = skin;
    out = std::move(m);
    return Status::ok();
  }

  [[nodiscard]] bool usable() const { return module_ != nullptr; }
  [[nodiscard]] const TopologyModel& module() const { return *module_; }
  [[nodiscard]] const Skeleton& skin() const { return skin_; }
  [[nodiscard]] int skin_joint_count() const { return skin_.joint_count(); }
  // SKEL joint driving skin joint j (-1 for a helper), and the skin joint of SKEL joint s (-1 for a tip).
  [[nodiscard]] int skel_joint(int j) const { return skel_of_[static_cast<std::size_t>(j)]; }
  [[nodiscard]] int skin_joint(int s) const { return skin_of_[static_cast<std::size_t>(s)]; }
  // Whether skin joint j's local translation changes from its node rest (re-parented feet, bind != rest).
  [[nodiscard]] bool translation_animated(int j) const { return translated_[static_cast<std::size_t>(j)] != 0; }

  [[nodiscard]] Status create_scratch(GltfModuleScratch& s) const {
    if (!usable()) return Status::error(ErrorCode::invalid_argument, "GltfModuleMap: not created (or no match)");
    const std::size_t Js = static_cast<std::size_t>(module_->joint_count()), J = skin_.parents.size();
    s.skel_pos.assign(Js, glm::vec3(0.0f));
    s.skel_rot.assign(Js, glm::quat(1, 0, 0, 0));
    s.skin_pos.assign(J, glm::vec3(0.0f));
    s.skin_rot.assign(J, glm::quat(1, 0, 0, 0));
    return Status::ok();
  }

  // One frame: SKEL local rotations (full, joint 0 in world with the facing:
  // RetargetContext::decode's output for the module) and SKEL joint 0's world
  // translation -> the skin's local rotations (they replace the node rest
  // rotations, folded nodes included), local translations (node rest except
  // where translation_animated; may be empty when the caller needs none) and
  // joint 0's translation. No allocation.
  [[nodiscard]] Status to_skin(Span<const glm::quat> skel_rotations, const glm::vec3& skel_root,
                               Span<glm::quat> skin_rotations, Span<glm::vec3> skin_translations, glm::vec3& skin_root,
                               GltfModuleScratch& scratch) const {
    if (!usable()) return Status::error(ErrorCode::invalid_argument, "GltfModuleMap: not created (or no match)");
    const std::size_t Js = static_cast<std::size_t>(module_->joint_count()), J = skin_.parents.size();
    if (skel_rotations.size() != Js || skin_rotations.size() != J ||
        (!skin_translations.empty() && skin_translations.size() != J))
      return Status::error(
          ErrorCode::size_mismatch,
          "GltfModuleMap::to_skin: %zu SKEL rotations (need %zu), %zu / %zu skin rotations / translations (need %zu)",
          skel_rotations.size(), Js, skin_rotations.size(), skin_translations.size(), J);
    if (scratch.skel_pos.size() != Js || scratch.skel_rot.size() != Js || scratch.skin_pos.size() != J ||
        scratch.skin_rot.size() != J)
      return Status::error(ErrorCode::size_mismatch, "GltfModuleMap::to_skin: scratch not made by create_scratch()");
    FkJob fk{&module_->skeleton(), 1, skel_rotations, Span<const glm::vec3>(&skel_root, 1), {}, scratch.skel_pos,
             scratch.skel_rot};
    UPE_TRY(fk.run());
    glm::quat* W = scratch.skin_rot.data();
    glm::vec3* P = scratch.skin_pos.data();
    for (std::size_t j = 0; j < J; ++j) {
      const int s = skel_of_[j];
      const int p = skin_.parents[j];
      if (s >= 0) {
        W[j] = glm::normalize(scratch.skel_rot[static_cast<std::size_t>(s)] * bind_[j]);
        P[j] = scratch.skel_pos[static_cast<std::size_t>(s)];
      } else if (j == 0) {  // a ground bone above the module's root: rest rotation, carries the root motion
        W[0] = skin_.rest_rotations[0];
        P[0] = scratch.skel_pos[0] - root_offset_;
      } else if (p < 0) {
        W[j] = skin_.rest_rotations[j];
        P[j] = skin_.rest_translations[j];
      } else {
        W[j] = glm::normalize(W[p] * skin_.rest_rotations[j]);
        P[j] = P[p] + W[p] * skin_.rest_translations[j];
      }
    }
    for (std::size_t j = 0; j < J; ++j) {
      const int p = skin_.parents[j];
      glm::vec3 t = skin_.rest_translations[j];
      if (p < 0) {
        skin_rotations[j] = W[j];
        t = P[j];
      } else {
        const glm::quat wp = glm::conjugate(W[p]);
        skin_rotations[j] = glm::normalize(wp * W[j]);
        if (translated_[j] != 0) t = wp * (P[j] - P[p]);
      }
      if (!skin_translations.empty()) skin_translations[j] = t;
    }
    skin_root = P[0];
    return Status::ok();
  }

 private:
  [[nodiscard]] static Status no_match(GltfModuleMatch& m, std::string why) {
    m.matches = false;
    m.why = std::move(why);
    return Status::ok();
  }

  const TopologyModel* module_ = nullptr;
  Skeleton skin_;
  std::vector<int> skel_of_, skin_of_;
  std::vector<unsigned char> translated_;
  std::vector<glm::quat> bind_;  // per skin joint: bind world rotation (mapped joints)
  int root_skin_ = 0;
  glm::vec3 root_offset_{0.0f};  // node rest position of the module's root relative to joint 0
};

}  // namespace upe
