// Joint mapping on the rigged glTF characters (needs tinygltf, so it is its own
// file: cross builds without tinygltf skip it).
#include <doctest/doctest.h>

#include <string>

#include "gltf_skeleton.hpp"
#include "joint_map_test_helpers.hpp"

using upe_test::check_map;
using upe_test::data_path;

TEST_CASE("joint map: glTF characters, overrides and the unmapped-joint error") {
  const std::string dir = data_path("gltf/");
  // Quaternius robot: a humanoid Blender rig whose hands are "Palm*" (no hand/wrist name).
  tinygltf::Model model;
  REQUIRE(upe_test::gltf::load_glb(dir + "Quaternius_Robot.glb", model).is_ok());
  upe_test::gltf::SkinSkeleton sk;
  REQUIRE(upe_test::gltf::skeleton_from_skin(model, 0, sk).is_ok());
  upe::JointMap m;
  upe::Status st = upe::map_joints_by_name(sk.skeleton, {}, m);
  CHECK(st.code() == upe::ErrorCode::unknown_joint);
  CHECK(std::string(st.message()) == "joint map: 2 required joints unmapped: left_wrist, right_wrist (add overrides)");
  const upe::JointNameOverride fix[] = {{"left_wrist", "Palm2.L"}, {"right_wrist", "Palm2.R"}};
  check_map(sk.skeleton,
            {{"pelvis", "Hips"},
             {"left_hip", "UpperLeg.L"},
             {"left_knee", "LowerLeg.L"},
             {"left_ankle", "Foot.L"},
             {"left_collar", "Shoulder.L"},
             {"left_shoulder", "UpperArm.L"},
             {"left_elbow", "LowerArm.L"},
             {"left_wrist", "Palm2.L"},
             {"neck", "Neck"},
             {"head", "Head"},
             {"left_middle1", "Middle1.L"},
             {"left_index1", "Index.L"}},
            fix);
  // Stamenov girl: "LowerSpine"/"UpperSpine", root "Root", palms again.
  tinygltf::Model girl;
  REQUIRE(upe_test::gltf::load_glb(dir + "Stamenov_girl.glb", girl).is_ok());
  REQUIRE(upe_test::gltf::skeleton_from_skin(girl, 0, sk).is_ok());
  const upe::JointNameOverride fix2[] = {{"left_wrist", "Palm.L"}, {"right_wrist", "Palm.R"}};
  check_map(sk.skeleton, {{"pelvis", "Root"}, {"spine1", "LowerSpine"}, {"spine3", "UpperSpine"}, {"neck", "Neck"}},
            fix2);
  // Override errors.
  const upe::JointNameOverride bad1[] = {{"left_wristt", "Palm.L"}};
  CHECK(upe::map_joints_by_name(sk.skeleton, bad1, m).code() == upe::ErrorCode::unknown_joint);
  const upe::JointNameOverride bad2[] = {{"left_wrist", "NoSuchJoint"}};
  CHECK(upe::map_joints_by_name(sk.skeleton, bad2, m).code() == upe::ErrorCode::unknown_joint);
  const upe::JointNameOverride dup[] = {{"left_wrist", "Palm.L"}, {"right_wrist", "Palm.L"}};
  CHECK(upe::map_joints_by_name(sk.skeleton, dup, m).code() == upe::ErrorCode::invalid_argument);
  // CesiumMan: no names to go by at all: everything through overrides, or a clear list.
  tinygltf::Model cesium;
  REQUIRE(upe_test::gltf::load_glb(dir + "CesiumMan.glb", cesium).is_ok());
  REQUIRE(upe_test::gltf::skeleton_from_skin(cesium, 0, sk).is_ok());
  st = upe::map_joints_by_name(sk.skeleton, {}, m);
  CHECK(st.code() == upe::ErrorCode::unknown_joint);
  CHECK(std::string(st.message()).find("left_knee") != std::string::npos);
}
