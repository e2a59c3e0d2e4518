// glTF targets (examples/gltf_character.hpp, used by upe-retarget): a clip of
// upe local rotations + root translation written as a character's animation
// and read back through glTF's own node hierarchy (tests/gltf_skeleton.hpp's
// 4x4 reference, folded non-joint nodes and scales included) lands every
// joint where upe's FK puts it; then a trained-model retarget onto CesiumMan
// mapped by name (examples/data/CesiumMan.map) is written and checked the
// same way, with its refiner error.
#if __has_include(<tiny_gltf.h>)
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "../examples/gltf_character.hpp"
#include "test_sequence_models.hpp"
#include "upe/fk.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/mapped_target.hpp"
#include "upe/retarget/sequence.hpp"

namespace {

namespace g = upe_test::gltf;

// Max distance (m) between upe FK of `clip` and the written file's animation sampled at the frame times.
float written_vs_fk(const std::string& path, const upe::Skeleton& s, const upe::Motion& clip) {
  tinygltf::Model m;
  REQUIRE(g::load_glb(path, m).is_ok());
  REQUIRE(m.animations.size() == 1);
  g::SkinSkeleton sk;
  REQUIRE(g::skeleton_from_skin(m, 0, sk).is_ok());
  const std::size_t J = static_cast<std::size_t>(s.joint_count());
  std::vector<glm::vec3> P(J);
  float worst = 0.0f;
  for (int f = 0; f < clip.frame_count; ++f) {
    std::vector<g::NodeLocal> locals = g::rest_locals(m);
    REQUIRE(g::sample_animation(m, 0, static_cast<float>(f * clip.frame_time), locals).is_ok());
    const std::vector<glm::dmat4> world = g::world_matrices(m, locals);
    upe::FkJob fk{&s,
                  1,
                  clip.frame_rotations(f),
                  upe::Span<const glm::vec3>(&clip.root_translations[static_cast<std::size_t>(f)], 1),
                  {},
                  P,
                  {}};
    REQUIRE(fk.run().is_ok());
    for (std::size_t j = 0; j < J; ++j) {
      const glm::dvec3 w(world[static_cast<std::size_t>(sk.joint_nodes[j])][3]);
      worst = std::max(worst, float(glm::length(w - glm::dvec3(P[j]))));
    }
  }
  return worst;
}

}  // namespace

TEST_CASE("cross-skeleton glTF: written animation reproduces upe FK (CesiumMan, Stamenov girl)") {
  for (const char* name : {"CesiumMan.glb", "Stamenov_girl.glb"}) {
    CAPTURE(name);
    upe_example::GltfCharacter ch;
    REQUIRE(upe_example::load_gltf_character(std::string(UPE_TEST_DATA_DIR) + "/gltf/" + name, ch).is_ok());
    const upe::Skeleton s = ch.skin.skeleton;
    const std::size_t J = static_cast<std::size_t>(s.joint_count());
    upe::Motion clip;
    clip.frame_count = 5;
    clip.joint_count = s.joint_count();
    clip.frame_time = 1.0 / 30.0;
    for (int f = 0; f < clip.frame_count; ++f) {
      for (std::size_t j = 0; j < J; ++j)
        clip.local_rotations.push_back(glm::normalize(
            s.rest_rotations[j] * upe::quat_from_axis_angle(glm::normalize(glm::vec3(1.0f, float(j % 3), float(f))),
                                                            0.2f * float((j + static_cast<std::size_t>(f)) % 4))));
      clip.root_translations.push_back(s.rest_translations[0] + glm::vec3(0.1f * float(f), 0.02f, -0.05f * float(f)));
    }
    const std::string out = std::string("/tmp/upe_test_written_") + name;
    const upe::Status st = upe_example::write_gltf_animation(ch, clip, out, "test");
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    const float worst = written_vs_fk(out, s, clip);
    MESSAGE(std::string(name) << ": written glTF vs upe FK, worst joint " << worst * 1000.0f << " mm");
    CHECK(worst <= 1e-4f);
    std::remove(out.c_str());
  }
}

TEST_CASE("cross-skeleton glTF: a held-out walk onto CesiumMan, mapped by name") {
  upe_test::TrainedModels models;
  // The shipped models/ are part of the repository: missing ones are a failure.
  REQUIRE_MESSAGE(upe_test::load_trained_models(models), "trained models not found (models/ or UPE_MODELS_DIR)");
  upe::Skeleton ss;
  upe::Motion full;
  REQUIRE(!upe_test::load_clip("cmu_mocap/m21_reduced_60fps/female-walk.bvh", "m21_walk.bvh", ss, full).empty());
  const upe::TopologyModel* sm = models.for_skeleton(ss);
  if (sm == nullptr) return;
  const upe::Motion clip = upe_test::subsample(full, upe_test::step_for_30hz(full), 60);
  upe_example::GltfCharacter ch;
  REQUIRE(upe_example::load_gltf_character(std::string(UPE_TEST_DATA_DIR) + "/gltf/CesiumMan.glb", ch).is_ok());
  // The override table of examples/data/CesiumMan.map.
  const upe::JointNameOverride ov[] = {{"pelvis", "Skeleton_torso_joint_1"},
                                       {"spine1", "Skeleton_torso_joint_2"},
                                       {"spine3", "torso_joint_3"},
                                       {"neck", "Skeleton_neck_joint_1"},
                                       {"head", "Skeleton_neck_joint_2"},
                                       {"left_shoulder", "Skeleton_arm_joint_L__4_"},
                                       {"left_elbow", "Skeleton_arm_joint_L__3_"},
                                       {"left_wrist", "Skeleton_arm_joint_L__2_"},
                                       {"right_shoulder", "Skeleton_arm_joint_R"},
                                       {"right_elbow", "Skeleton_arm_joint_R__2_"},
                                       {"right_wrist", "Skeleton_arm_joint_R__3_"},
                                       {"left_hip", "leg_joint_L_1"},
                                       {"left_knee", "leg_joint_L_2"},
                                       {"left_ankle", "leg_joint_L_3"},
                                       {"left_foot", "leg_joint_L_5"},
                                       {"right_hip", "leg_joint_R_1"},
                                       {"right_knee", "leg_joint_R_2"},
                                       {"right_ankle", "leg_joint_R_3"},
                                       {"right_foot", "leg_joint_R_5"}};
  upe::JointMap map;
  upe::Status st = upe::map_joints_by_name(ch.skin.skeleton, ov, map);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  upe::RetargetContext enc;
  REQUIRE(upe::RetargetContext::create(models.core, sm, nullptr, 1, {}, enc, &ss).is_ok());
  upe::LatentSequence seq;
  REQUIRE(upe::encode_sequence(enc, clip, seq).is_ok());
  upe::MappedTargetContext dec;
  st = upe::MappedTargetContext::create(models.core, ch.skin.skeleton, map, 1, {}, dec);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  upe::Motion out;
  REQUIRE(upe::decode_sequence(dec, seq, out).is_ok());
  // Root motion scaled by the root heights (CesiumMan is ~0.7 of the source's).
  CHECK(dec.root_scale() == doctest::Approx(dec.target_root_height() / seq.root_height));
  const std::string path = "/tmp/upe_test_cesium_walk.glb";
  REQUIRE(upe_example::write_gltf_animation(ch, out, path, "walk").is_ok());
  const float worst = written_vs_fk(path, ch.skin.skeleton, out);
  CHECK(worst <= 1e-4f);
  std::remove(path.c_str());
  // Refiner: the mapped joints reach the decoded anchor joints (last frame).
  const upe::IkResult& r = dec.ik_result(0);
  MESSAGE("CesiumMan (19 joints mapped): last frame refiner RMS " << r.rms_error * 100.0f << " cm, worst "
                                                                  << r.max_error * 100.0f << " cm");
  CHECK(r.rms_error <= 0.05f);
}
#endif
