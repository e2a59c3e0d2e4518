// The five shipped glTF character modules (MODULE_CONTRACT.md 3.1) on their
// skins (upe/retarget/gltf_module.hpp): each matches its own skin and no other;
// SKEL poses converted to the skin's node rotations land every mapped joint
// where the SKEL's FK puts it, through glTF's own node hierarchy (tests/
// gltf_skeleton.hpp's 4x4 reference: rest locals with the rotations, and the
// animated translations, replaced); and a held-out CMU walk retargeted onto
// each character through its module leaves the refiner's joints within a bound.
#if __has_include(<tiny_gltf.h>)
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "../examples/gltf_character.hpp"
#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/gltf_module.hpp"
#include "upe/retarget/retarget.hpp"
#include "upe/retarget/skeleton_match.hpp"

namespace {

namespace g = upe_test::gltf;

const char* const kCharacters[] = {"CesiumMan", "RiggedFigure", "Quaternius_Robot", "Quaternius_Wizard",
                                   "Stamenov_girl"};

std::string models_dir() { return std::string(UPE_TEST_DATA_DIR) + "/../../models/"; }

bool exists(const std::string& p) {
  if (std::FILE* f = std::fopen(p.c_str(), "rb")) {
    std::fclose(f);
    return true;
  }
  return false;
}

struct Character {
  std::string name;
  upe::TopologyModel module;
  upe::GltfBindForm form;
  upe_example::GltfCharacter gltf;
  std::vector<glm::vec3> bind_pos;
  std::vector<glm::quat> bind_rot;
  [[nodiscard]] upe::GltfSkinBind bind() const { return {bind_pos, bind_rot}; }
};

struct Shipped {
  upe::CoreModel core;
  std::vector<std::unique_ptr<Character>> chars;
  bool ok = false;
  Shipped() {
    if (!exists(models_dir() + "core_bf16.upew")) return;
    REQUIRE(upe::CoreModel::load_file((models_dir() + "core_bf16.upew").c_str(), core).is_ok());
    for (const char* n : kCharacters) {
      const std::string path = models_dir() + n + "_bf16.upew";
      if (!exists(path)) continue;
      auto c = std::make_unique<Character>();
      c->name = n;
      std::vector<uint8_t> bytes;
      upe::WeightsFile wf;
      REQUIRE(upe::read_file_bytes(path.c_str(), bytes).is_ok());
      REQUIRE(upe::WeightsFile::parse(bytes, wf).is_ok());
      REQUIRE(upe::TopologyModel::load(wf, core, c->module).is_ok());
      const upe::Status st = upe::GltfBindForm::read(wf, c->module.joint_count(), c->form);
      REQUIRE_MESSAGE(st.is_ok(), st.message());
      REQUIRE(
          upe_example::load_gltf_character(std::string(UPE_TEST_DATA_DIR) + "/gltf/" + n + ".glb", c->gltf).is_ok());
      REQUIRE(g::skin_bind_pose(c->gltf.model, c->gltf.skin_index, c->gltf.skin, c->bind_pos, c->bind_rot).is_ok());
      chars.push_back(std::move(c));
    }
    ok = !chars.empty();
  }
};

const Shipped& shipped() {
  static const Shipped s;
  return s;
}

}  // namespace

TEST_CASE("gltf module: every shipped character module matches its own skin and no other") {
  const Shipped& s = shipped();
  if (!s.ok) {
    MESSAGE("models/ has no glTF character modules: skipped");
    return;
  }
  CHECK(s.chars.size() == 5);
  for (const auto& c : s.chars) {
    CAPTURE(c->name);
    upe::GltfModuleMap map;
    upe::GltfModuleMatch m;
    upe::Status st = upe::GltfModuleMap::create(c->module, c->form, c->gltf.skin.skeleton, c->bind(), {}, map, m);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    CHECK_MESSAGE(m.matches, m.why);
    MESSAGE(c->name << ": " << m.mapped << " skin joints mapped, " << m.helpers << " helpers, " << m.reparented
                    << " re-parented, " << m.tips << " tips, " << m.translated << " translations animated; height "
                    << m.height << " m, bind positions within " << m.worst_position * m.height * 1000.0f
                    << " mm, bind rotations within " << m.worst_rotation_deg << " deg");
    CHECK(m.worst_position < 1e-5f);
    CHECK(m.worst_rotation_deg < 0.01f);
    int named = 0;
    for (const std::string& n : c->form.nodes) named += n.empty() ? 0 : 1;
    CHECK(m.mapped == named);
    CHECK(m.mapped + m.helpers == c->gltf.skin.skeleton.joint_count());
    if (c->name.rfind("Quaternius", 0) == 0) CHECK(m.reparented == 2);  // the feet
    // The node rest alone (no bind pose given): the Wizard and the girl are staged away from their bind pose.
    upe::GltfModuleMap rest_map;
    upe::GltfModuleMatch rm;
    REQUIRE(upe::GltfModuleMap::create(c->module, c->form, c->gltf.skin.skeleton, {}, {}, rest_map, rm).is_ok());
    CHECK(rm.matches == (c->name != "Quaternius_Wizard" && c->name != "Stamenov_girl"));
    for (const auto& o : s.chars) {
      if (o.get() == c.get()) continue;
      upe::GltfModuleMap om;
      upe::GltfModuleMatch x;
      st = upe::GltfModuleMap::create(c->module, c->form, o->gltf.skin.skeleton, o->bind(), {}, om, x);
      REQUIRE_MESSAGE(st.is_ok(), st.message());
      CHECK_MESSAGE(!x.matches, c->name << " on " << o->name);
      CHECK(!om.usable());
    }
  }
}

TEST_CASE("gltf module: converted SKEL poses put every mapped skin joint where the SKEL's FK does") {
  const Shipped& s = shipped();
  if (!s.ok) return;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (const auto& c : s.chars) {
    CAPTURE(c->name);
    upe::GltfModuleMap map;
    upe::GltfModuleMatch m;
    REQUIRE(upe::GltfModuleMap::create(c->module, c->form, c->gltf.skin.skeleton, c->bind(), {}, map, m).is_ok());
    REQUIRE(m.matches);
    upe::GltfModuleScratch scratch;
    REQUIRE(map.create_scratch(scratch).is_ok());
    const upe::Skeleton& sk = c->module.skeleton();
    const upe::Skeleton& skin = c->gltf.skin.skeleton;
    const std::size_t Js = static_cast<std::size_t>(sk.joint_count()), J = static_cast<std::size_t>(skin.joint_count());
    const tinygltf::Model& model = c->gltf.model;
    const std::vector<g::NodeLocal> rest = g::rest_locals(model);
    const std::vector<glm::dmat4> rest_world = g::world_matrices(model, rest);
    // Per skin joint the folded similarity F and the parent's cumulative scale (write_gltf_animation's inverse).
    std::vector<g::Similarity> folded(J);
    std::vector<float> parent_scale(J, 1.0f);
    for (std::size_t j = 0; j < J; ++j) {
      for (int f : c->gltf.skin.folded_nodes[j]) {
        g::Similarity o;
        REQUIRE(g::node_similarity(model, rest[static_cast<std::size_t>(f)], f, o).is_ok());
        folded[j] = g::compose(folded[j], o);
      }
      const int p = skin.parents[j];
      if (p >= 0)
        parent_scale[j] = static_cast<float>(glm::length(glm::dvec3(
            rest_world[static_cast<std::size_t>(c->gltf.skin.joint_nodes[static_cast<std::size_t>(p)])][0])));
    }
    float worst = 0.0f, worst_rot = 0.0f;
    std::vector<glm::quat> R(Js), Q(J);
    std::vector<glm::vec3> T(J), P(Js);
    std::vector<glm::quat> G(Js);
    for (int pose = 0; pose < 6; ++pose) {
      for (std::size_t j = 0; j < Js; ++j) {
        const glm::vec3 axis = glm::normalize(glm::vec3(u(rng), u(rng), u(rng)) + glm::vec3(1e-3f));
        R[j] = upe::quat_from_axis_angle(axis, pose == 0 ? 0.0f : 1.2f * u(rng));
      }
      const glm::vec3 root(0.5f * u(rng), 1.0f + 0.2f * u(rng), 0.5f * u(rng));
      glm::vec3 skin_root;
      REQUIRE(map.to_skin(R, root, Q, T, skin_root, scratch).is_ok());
      upe::FkJob fk{&sk, 1, R, upe::Span<const glm::vec3>(&root, 1), {}, P, G};
      REQUIRE(fk.run().is_ok());
      // glTF's own hierarchy: the node rotations (and animated translations) replaced.
      std::vector<g::NodeLocal> locals = rest;
      for (std::size_t j = 0; j < J; ++j) {
        g::NodeLocal& l = locals[static_cast<std::size_t>(c->gltf.skin.joint_nodes[j])];
        const glm::quat fq = glm::conjugate(folded[j].q);
        l.q = glm::normalize(fq * Q[j]);
        if (j == 0)
          l.t = fq * ((skin_root - folded[0].t) / folded[0].s);
        else if (map.translation_animated(static_cast<int>(j)))
          l.t = fq * ((T[j] / parent_scale[j] - folded[j].t) / folded[j].s);
      }
      const std::vector<glm::dmat4> world = g::world_matrices(model, locals);
      for (std::size_t j = 0; j < J; ++j) {
        const int sj = map.skel_joint(static_cast<int>(j));
        if (sj < 0) continue;
        const glm::dmat4& w = world[static_cast<std::size_t>(c->gltf.skin.joint_nodes[j])];
        worst = std::max(worst, float(glm::length(glm::dvec3(w[3]) - glm::dvec3(P[static_cast<std::size_t>(sj)]))));
        // The bone's world orientation: G'_s B_j.
        const glm::mat3 rw(glm::normalize(glm::vec3(w[0])), glm::normalize(glm::vec3(w[1])),
                           glm::normalize(glm::vec3(w[2])));
        const glm::quat want = G[static_cast<std::size_t>(sj)] * c->bind_rot[j];
        const glm::quat e = glm::conjugate(glm::normalize(glm::quat(rw))) * glm::normalize(want);
        worst_rot = std::max(worst_rot, 2.0f * std::asin(std::min(1.0f, glm::length(glm::vec3(e.x, e.y, e.z)))));
      }
    }
    MESSAGE(c->name << ": skin FK vs SKEL FK, worst mapped joint " << worst * 1000.0f << " mm (" << worst / m.height
                    << " x height), worst bone rotation " << worst_rot * 57.29578f << " deg");
    CHECK(worst <= 1e-4f * m.height);
    CHECK(worst_rot <= 1e-4f);
  }
}

TEST_CASE("gltf module: a held-out CMU walk onto every character through its module (refiner residual)") {
  const Shipped& s = shipped();
  if (!s.ok) return;
  upe::TopologyModel cmu;
  if (!exists(models_dir() + "cmu_mb_bf16.upew")) return;
  REQUIRE(upe::TopologyModel::load_file((models_dir() + "cmu_mb_bf16.upew").c_str(), s.core, cmu).is_ok());
  upe::Skeleton ss;
  upe::Motion clip;
  REQUIRE(
      upe::read_bvh_file(std::string(UPE_TEST_DATA_DIR) + "/../../examples/data/cmu_mb_walk_02_01.bvh", {}, ss, clip)
          .is_ok());
  upe::SkeletonMatch sm;
  REQUIRE(upe::match_skeleton(cmu.skeleton(), ss, sm).is_ok());
  REQUIRE(sm.matches);
  if (sm.frames_differ) {
    for (int f = 0; f < clip.frame_count; ++f) {
      upe::Span<glm::quat> r(clip.local_rotations.data() + static_cast<std::size_t>(f) * ss.parents.size(),
                             ss.parents.size());
      REQUIRE(upe::to_module_frames(sm, ss.parents, r).is_ok());
    }
    ss = upe::in_module_frames(sm, ss);
  }
  const int frames = std::min(30, clip.frame_count);
  // Measured (30 frames, bf16 models, AVX-512 here), worst frame RMS / worst joint (cm): CesiumMan 3.9 / 8.2,
  // RiggedFigure 3.2 / 7.4, Robot 27.1 / 66.3, Wizard 13.3 / 27.7, girl 9.6 / 20.9. The residual is g's: its
  // joints are not a pose of the SKEL (bones off their lengths by 1.5, 1.4, 25, 5.1 and 3.2 cm on average), not
  // the conversion (exact, above). Bounds: about 1.5x the measured (metres).
  struct Bound {
    const char* name;
    float rms, worst;
  };
  const Bound bounds[] = {{"CesiumMan", 0.06f, 0.12f},
                          {"RiggedFigure", 0.05f, 0.11f},
                          {"Quaternius_Robot", 0.40f, 1.00f},
                          {"Quaternius_Wizard", 0.20f, 0.42f},
                          {"Stamenov_girl", 0.15f, 0.32f}};
  for (const auto& c : s.chars) {
    CAPTURE(c->name);
    float kRmsBound = 0.0f, kWorstBound = 0.0f;
    for (const Bound& b : bounds)
      if (c->name == b.name) {
        kRmsBound = b.rms;
        kWorstBound = b.worst;
      }
    upe::GltfModuleMap map;
    upe::GltfModuleMatch m;
    REQUIRE(upe::GltfModuleMap::create(c->module, c->form, c->gltf.skin.skeleton, c->bind(), {}, map, m).is_ok());
    REQUIRE(m.matches);
    upe::GltfModuleScratch scratch;
    REQUIRE(map.create_scratch(scratch).is_ok());
    upe::RetargetOptions opt;
    opt.refine = true;
    opt.frame_time = clip.frame_time;
    upe::RetargetContext enc, dec;
    REQUIRE(upe::RetargetContext::create(s.core, &cmu, nullptr, 1, opt, enc, &ss).is_ok());
    REQUIRE(upe::RetargetContext::create(s.core, nullptr, &c->module, 1, opt, dec).is_ok());
    REQUIRE(dec.set_root_scale(dec.target_root_height() / enc.source_root_height()).is_ok());
    const std::size_t Js = static_cast<std::size_t>(c->module.joint_count());
    const std::size_t J = static_cast<std::size_t>(c->gltf.skin.skeleton.joint_count());
    std::vector<float> latent(static_cast<std::size_t>(s.core.latent_size()));
    std::vector<glm::quat> R(Js), Q(J);
    std::vector<glm::vec3> T(J);
    double mean_rms = 0.0, worst_rms = 0.0, worst_joint = 0.0, initial = 0.0, bone_err = 0.0;
    for (int f = 0; f < frames; ++f) {
      const glm::vec3 root = clip.root_translations[static_cast<std::size_t>(f)];
      upe::RootMotion rm;
      upe::RootFrame fr;
      REQUIRE(enc.encode(clip.frame_rotations(f), upe::Span<const glm::vec3>(&root, 1), latent,
                         upe::Span<upe::RootMotion>(&rm, 1), 1, upe::Span<upe::RootFrame>(&fr, 1))
                  .is_ok());
      glm::vec3 out_root;
      REQUIRE(dec.decode(latent, upe::Span<const upe::RootMotion>(&rm, 1), R, upe::Span<glm::vec3>(&out_root, 1), 1,
                         upe::Span<const upe::RootFrame>(&fr, 1))
                  .is_ok());
      const upe::IkResult& r = dec.ik_result(0);
      mean_rms += double(r.rms_error) / frames;
      worst_rms = std::max(worst_rms, double(r.rms_error));
      worst_joint = std::max(worst_joint, double(r.max_error));
      initial += double(r.initial_max_error) / frames;
      // How far g's joints are from a pose of the SKEL: bone lengths.
      const upe::Span<const float> qt = dec.predicted_target_joints(0);
      const upe::Skeleton& sk = c->module.skeleton();
      for (std::size_t j = 1; j < Js; ++j) {
        const std::size_t p = static_cast<std::size_t>(sk.parents[j]);
        const glm::vec3 d(qt[3 * j] - qt[3 * p], qt[3 * j + 1] - qt[3 * p + 1], qt[3 * j + 2] - qt[3 * p + 2]);
        bone_err += double(std::abs(glm::length(d) - glm::length(sk.rest_translations[j]))) / double(frames * (Js - 1));
      }
      glm::vec3 skin_root;
      REQUIRE(map.to_skin(R, out_root, Q, T, skin_root, scratch).is_ok());
      for (const glm::quat& q : Q) REQUIRE(std::isfinite(q.w));
    }
    MESSAGE(c->name << " through its module, " << frames << " frames: refiner RMS " << mean_rms * 100.0
                    << " cm mean (worst frame " << worst_rms * 100.0 << "), worst joint " << worst_joint * 100.0
                    << " cm (before the refiner: worst joint " << initial * 100.0
                    << " cm mean; g's bones off the SKEL's lengths by " << bone_err * 100.0 << " cm mean)");
    CHECK(worst_rms <= kRmsBound);
    CHECK(worst_joint <= kWorstBound);
  }
}
#endif
