// Joint mapping by name: real skeletons of every shipped convention (BVH, ASF,
// glTF characters) and synthetic name sets of the engine conventions.
#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "joint_map_test_helpers.hpp"
#include "upe/io/asf_amc.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/joint_map.hpp"

using upe_test::check_map;
using upe_test::data_path;

namespace {

upe::Skeleton bvh_skeleton(const char* file) {
  upe::Skeleton s;
  upe::Motion m;
  const upe::Status st = upe::read_bvh_file(data_path(std::string("bvh/") + file), {}, s, m);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  return s;
}

// A chain skeleton from names and parent names (offsets 0.1 along +Y so spine joints count).
upe::Skeleton named(const std::vector<std::pair<const char*, const char*>>& joints) {
  upe::Skeleton s;
  for (const auto& [name, parent] : joints) s.add_joint(name, parent ? s.find(parent) : -1, {0, 0.1f, 0});
  REQUIRE(upe::validate_skeleton(s).is_ok());
  return s;
}

}  // namespace

TEST_CASE("joint map: name parsing") {
  auto p = upe::parse_joint_name("mixamorig:LeftHandIndex1");
  CHECK(p.side == 1);
  CHECK(p.key == "index1");
  p = upe::parse_joint_name("upperarm_r");
  CHECK(p.side == -1);
  CHECK(p.key == "upperarm");
  p = upe::parse_joint_name("Bip01 L Forearm");
  CHECK(p.side == 1);
  CHECK(p.key == "forearm");
  p = upe::parse_joint_name("lfemur");
  CHECK(p.side == 1);
  CHECK(p.key == "femur");
  p = upe::parse_joint_name("lowerback");
  CHECK(p.side == 0);
  CHECK(p.key == "lowerback");
  p = upe::parse_joint_name("LHipJoint");
  CHECK(p.side == 1);
  CHECK(p.key == "hipjoint");
  p = upe::parse_joint_name("LeftThumbProximal");
  CHECK(p.key == "thumb2");
  p = upe::parse_joint_name("upper_arm.L");
  CHECK(p.side == 1);
  CHECK(p.key == "upperarm");
  p = upe::parse_joint_name("spine_03");
  CHECK(p.key == "spine3");
}

TEST_CASE("joint map: CMU BVH conventions, Daz, FAIR (tests/data/bvh)") {
  check_map(bvh_skeleton("mb2010_01_01.bvh"), {{"pelvis", "Hips"},
                                               {"left_hip", "LeftUpLeg"},
                                               {"left_knee", "LeftLeg"},
                                               {"left_ankle", "LeftFoot"},
                                               {"left_foot", "LeftToeBase"},
                                               {"spine1", "Spine"},
                                               {"spine3", "Spine1"},
                                               {"neck", "Neck1"},
                                               {"head", "Head"},
                                               {"left_collar", "LeftShoulder"},
                                               {"left_shoulder", "LeftArm"},
                                               {"right_elbow", "RightForeArm"},
                                               {"right_wrist", "RightHand"},
                                               {"left_index1", "LeftHandIndex1"},
                                               {"left_thumb1", "LThumb"}});
  check_map(bvh_skeleton("max_131_01.bvh"), {{"pelvis", "Hips"},
                                             {"left_hip", "LeftHip"},
                                             {"left_knee", "LeftKnee"},
                                             {"left_ankle", "LeftAnkle"},
                                             {"left_foot", "LeftToe"},
                                             {"neck", "Neck"},
                                             {"left_collar", "LeftCollar"},
                                             {"left_shoulder", "LeftShoulder"},
                                             {"left_elbow", "LeftElbow"},
                                             {"left_wrist", "LeftWrist"},
                                             {"right_thumb1", "RThumb"},
                                             {"spine1", "Chest"}});
  check_map(bvh_skeleton("daz_acrnn_salsa_01.bvh"), {{"pelvis", "hip"},
                                                     {"left_hip", "lThigh"},
                                                     {"right_knee", "rShin"},
                                                     {"left_ankle", "lFoot"},
                                                     {"spine1", "abdomen"},
                                                     {"spine3", "chest"},
                                                     {"neck", "neck"},
                                                     {"left_collar", "lCollar"},
                                                     {"left_shoulder", "lShldr"},
                                                     {"left_elbow", "lForeArm"},
                                                     {"left_wrist", "lHand"},
                                                     {"left_middle2", "lMid2"},
                                                     {"right_pinky1", "rPinky1"},
                                                     {"left_thumb2", "lThumb2"}});
  check_map(bvh_skeleton("m21_walk.bvh"),
            {{"neck", "Neck1"}, {"left_collar", "LeftShoulder"}, {"left_foot", "LeftToeBase"}});
  check_map(bvh_skeleton("fair1_dab.bvh"), {{"spine1", "Spine"},
                                            {"spine2", "Spine2"},
                                            {"spine3", "Spine3"},
                                            {"neck", "Neck"},
                                            {"left_thumb1", "LeftHandThumb1"}});
}

TEST_CASE("joint map: CMU ASF names") {
  upe::Skeleton s;
  upe::Motion m;
  REQUIRE(
      upe::read_asf_amc_files(data_path("asf_amc/01.asf"), data_path("asf_amc/01_01_f600-618.amc"), {}, s, m).is_ok());
  check_map(s, {{"pelvis", "root"},
                {"left_hip", "lfemur"},
                {"left_knee", "ltibia"},
                {"left_ankle", "lfoot"},
                {"left_foot", "ltoes"},
                {"left_collar", "lclavicle"},
                {"left_shoulder", "lhumerus"},
                {"left_elbow", "lradius"},
                {"left_wrist", "lwrist"},
                {"neck", "upperneck"},
                {"head", "head"},
                {"spine3", "thorax"},
                {"left_thumb1", "lthumb"}});
}

TEST_CASE("joint map: engine conventions (Mixamo, Unreal, Godot, Blender, UpperArm_L, 3ds Max Biped)") {
  check_map(named({{"mixamorig:Hips", nullptr},
                   {"mixamorig:Spine", "mixamorig:Hips"},
                   {"mixamorig:Spine1", "mixamorig:Spine"},
                   {"mixamorig:Spine2", "mixamorig:Spine1"},
                   {"mixamorig:Neck", "mixamorig:Spine2"},
                   {"mixamorig:Head", "mixamorig:Neck"},
                   {"mixamorig:LeftShoulder", "mixamorig:Spine2"},
                   {"mixamorig:LeftArm", "mixamorig:LeftShoulder"},
                   {"mixamorig:LeftForeArm", "mixamorig:LeftArm"},
                   {"mixamorig:LeftHand", "mixamorig:LeftForeArm"},
                   {"mixamorig:LeftHandThumb1", "mixamorig:LeftHand"},
                   {"mixamorig:RightShoulder", "mixamorig:Spine2"},
                   {"mixamorig:RightArm", "mixamorig:RightShoulder"},
                   {"mixamorig:RightForeArm", "mixamorig:RightArm"},
                   {"mixamorig:RightHand", "mixamorig:RightForeArm"},
                   {"mixamorig:LeftUpLeg", "mixamorig:Hips"},
                   {"mixamorig:LeftLeg", "mixamorig:LeftUpLeg"},
                   {"mixamorig:LeftFoot", "mixamorig:LeftLeg"},
                   {"mixamorig:LeftToeBase", "mixamorig:LeftFoot"},
                   {"mixamorig:RightUpLeg", "mixamorig:Hips"},
                   {"mixamorig:RightLeg", "mixamorig:RightUpLeg"},
                   {"mixamorig:RightFoot", "mixamorig:RightLeg"}}),
            {{"pelvis", "mixamorig:Hips"},
             {"left_collar", "mixamorig:LeftShoulder"},
             {"left_shoulder", "mixamorig:LeftArm"},
             {"left_knee", "mixamorig:LeftLeg"},
             {"spine2", "mixamorig:Spine1"},
             {"left_thumb1", "mixamorig:LeftHandThumb1"}});
  check_map(named({{"root", nullptr},
                   {"pelvis", "root"},
                   {"spine_01", "pelvis"},
                   {"spine_02", "spine_01"},
                   {"spine_03", "spine_02"},
                   {"neck_01", "spine_03"},
                   {"head", "neck_01"},
                   {"clavicle_l", "spine_03"},
                   {"upperarm_l", "clavicle_l"},
                   {"upperarm_twist_01_l", "upperarm_l"},
                   {"lowerarm_l", "upperarm_l"},
                   {"hand_l", "lowerarm_l"},
                   {"index_01_l", "hand_l"},
                   {"thumb_01_l", "hand_l"},
                   {"clavicle_r", "spine_03"},
                   {"upperarm_r", "clavicle_r"},
                   {"lowerarm_r", "upperarm_r"},
                   {"hand_r", "lowerarm_r"},
                   {"thigh_l", "pelvis"},
                   {"calf_l", "thigh_l"},
                   {"foot_l", "calf_l"},
                   {"ball_l", "foot_l"},
                   {"thigh_r", "pelvis"},
                   {"calf_r", "thigh_r"},
                   {"foot_r", "calf_r"}}),
            {{"pelvis", "pelvis"},
             {"left_hip", "thigh_l"},
             {"left_knee", "calf_l"},
             {"left_foot", "ball_l"},
             {"left_collar", "clavicle_l"},
             {"left_shoulder", "upperarm_l"},
             {"left_elbow", "lowerarm_l"},
             {"neck", "neck_01"},
             {"spine1", "spine_01"},
             {"spine3", "spine_03"},
             {"left_index1", "index_01_l"}});
  check_map(named({{"Hips", nullptr},
                   {"Spine", "Hips"},
                   {"Chest", "Spine"},
                   {"UpperChest", "Chest"},
                   {"Neck", "UpperChest"},
                   {"Head", "Neck"},
                   {"LeftShoulder", "UpperChest"},
                   {"LeftUpperArm", "LeftShoulder"},
                   {"LeftLowerArm", "LeftUpperArm"},
                   {"LeftHand", "LeftLowerArm"},
                   {"LeftThumbMetacarpal", "LeftHand"},
                   {"LeftThumbProximal", "LeftThumbMetacarpal"},
                   {"LeftIndexProximal", "LeftHand"},
                   {"LeftIndexIntermediate", "LeftIndexProximal"},
                   {"LeftLittleDistal", "LeftHand"},
                   {"RightShoulder", "UpperChest"},
                   {"RightUpperArm", "RightShoulder"},
                   {"RightLowerArm", "RightUpperArm"},
                   {"RightHand", "RightLowerArm"},
                   {"LeftUpperLeg", "Hips"},
                   {"LeftLowerLeg", "LeftUpperLeg"},
                   {"LeftFoot", "LeftLowerLeg"},
                   {"LeftToes", "LeftFoot"},
                   {"RightUpperLeg", "Hips"},
                   {"RightLowerLeg", "RightUpperLeg"},
                   {"RightFoot", "RightLowerLeg"}}),
            {{"left_shoulder", "LeftUpperArm"},
             {"left_elbow", "LeftLowerArm"},
             {"left_knee", "LeftLowerLeg"},
             {"left_foot", "LeftToes"},
             {"left_thumb1", "LeftThumbMetacarpal"},
             {"left_thumb2", "LeftThumbProximal"},
             {"left_index2", "LeftIndexIntermediate"},
             {"left_pinky3", "LeftLittleDistal"},
             {"spine2", "Chest"},
             {"spine3", "UpperChest"}});
  check_map(named({{"hips", nullptr},
                   {"spine", "hips"},
                   {"chest", "spine"},
                   {"neck", "chest"},
                   {"head", "neck"},
                   {"shoulder.L", "chest"},
                   {"upper_arm.L", "shoulder.L"},
                   {"forearm.L", "upper_arm.L"},
                   {"hand.L", "forearm.L"},
                   {"shoulder.R", "chest"},
                   {"upper_arm.R", "shoulder.R"},
                   {"forearm.R", "upper_arm.R"},
                   {"hand.R", "forearm.R"},
                   {"thigh.L", "hips"},
                   {"shin.L", "thigh.L"},
                   {"foot.L", "shin.L"},
                   {"toe.L", "foot.L"},
                   {"thigh.R", "hips"},
                   {"shin.R", "thigh.R"},
                   {"foot.R", "shin.R"}}),
            {{"left_shoulder", "upper_arm.L"},
             {"left_collar", "shoulder.L"},
             {"right_knee", "shin.R"},
             {"left_foot", "toe.L"}});
  check_map(named({{"Hips", nullptr},
                   {"Spine", "Hips"},
                   {"Neck", "Spine"},
                   {"Head", "Neck"},
                   {"Shoulder_L", "Spine"},
                   {"UpperArm_L", "Shoulder_L"},
                   {"LowerArm_L", "UpperArm_L"},
                   {"Hand_L", "LowerArm_L"},
                   {"Shoulder_R", "Spine"},
                   {"UpperArm_R", "Shoulder_R"},
                   {"LowerArm_R", "UpperArm_R"},
                   {"Hand_R", "LowerArm_R"},
                   {"UpperLeg_L", "Hips"},
                   {"LowerLeg_L", "UpperLeg_L"},
                   {"Foot_L", "LowerLeg_L"},
                   {"UpperLeg_R", "Hips"},
                   {"LowerLeg_R", "UpperLeg_R"},
                   {"Foot_R", "LowerLeg_R"}}),
            {{"right_shoulder", "UpperArm_R"}, {"right_wrist", "Hand_R"}, {"left_ankle", "Foot_L"}});
  check_map(named({{"Bip01 Pelvis", nullptr},
                   {"Bip01 Spine", "Bip01 Pelvis"},
                   {"Bip01 Neck", "Bip01 Spine"},
                   {"Bip01 Head", "Bip01 Neck"},
                   {"Bip01 L Clavicle", "Bip01 Neck"},
                   {"Bip01 L UpperArm", "Bip01 L Clavicle"},
                   {"Bip01 L Forearm", "Bip01 L UpperArm"},
                   {"Bip01 L Hand", "Bip01 L Forearm"},
                   {"Bip01 R Clavicle", "Bip01 Neck"},
                   {"Bip01 R UpperArm", "Bip01 R Clavicle"},
                   {"Bip01 R Forearm", "Bip01 R UpperArm"},
                   {"Bip01 R Hand", "Bip01 R Forearm"},
                   {"Bip01 L Thigh", "Bip01 Pelvis"},
                   {"Bip01 L Calf", "Bip01 L Thigh"},
                   {"Bip01 L Foot", "Bip01 L Calf"},
                   {"Bip01 L Toe0", "Bip01 L Foot"},
                   {"Bip01 R Thigh", "Bip01 Pelvis"},
                   {"Bip01 R Calf", "Bip01 R Thigh"},
                   {"Bip01 R Foot", "Bip01 R Calf"}}),
            {{"pelvis", "Bip01 Pelvis"},
             {"left_knee", "Bip01 L Calf"},
             {"left_foot", "Bip01 L Toe0"},
             {"left_collar", "Bip01 L Clavicle"}});
}

TEST_CASE("joint map: a skeleton with no known names gets every required joint listed, uncut") {
  upe::JointMap m;
  const upe::Status st = upe::map_joints_by_name(named({{"Bone", nullptr}, {"Bone.001", "Bone"}}), {}, m);
  CHECK(st.code() == upe::ErrorCode::unknown_joint);
  CHECK(std::string(st.message()) ==
        "joint map: 15 required joints unmapped: pelvis, left_hip, right_hip, left_knee, right_knee, left_ankle, "
        "right_ankle, neck, head, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist "
        "(add overrides)");
}
