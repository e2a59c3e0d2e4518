// match_skeleton (retarget/skeleton_match.hpp): the same skeleton, the same
// skeleton with every joint frame turned by a random constant, renamed
// joints, left and right swapped, different rest shapes, different trees and
// invalid skeletons. Conversions are checked against FK of the original.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/retarget/skeleton_match.hpp"

namespace {

// A standing human in metres, Y up, facing +Z, its left along +X. The knees
// bend a little so that not every bone lies along an axis.
upe::Skeleton human() {
  upe::Skeleton s;
  const int hips = s.add_joint("Hips", -1, {0.0f, 0.95f, 0.0f});
  for (int side = 0; side < 2; ++side) {
    const std::string n = side == 0 ? "Left" : "Right";
    const float x = side == 0 ? 1.0f : -1.0f;
    const int up = s.add_joint(n + "UpLeg", hips, {0.09f * x, -0.05f, 0.0f});
    const int leg = s.add_joint(n + "Leg", up, {0.01f * x, -0.43f, 0.02f});
    const int foot = s.add_joint(n + "Foot", leg, {-0.01f * x, -0.42f, -0.02f});
    s.add_joint(n + "ToeBase", foot, {0.0f, -0.05f, 0.14f});
  }
  const int spine = s.add_joint("Spine", hips, {0.0f, 0.10f, -0.01f});
  const int spine1 = s.add_joint("Spine1", spine, {0.0f, 0.15f, 0.0f});
  const int neck = s.add_joint("Neck", spine1, {0.0f, 0.20f, 0.01f});
  const int head = s.add_joint("Head", neck, {0.0f, 0.10f, 0.0f});
  s.add_joint("HeadTop_End", head, {0.0f, 0.15f, 0.02f});
  for (int side = 0; side < 2; ++side) {
    const std::string n = side == 0 ? "Left" : "Right";
    const float x = side == 0 ? 1.0f : -1.0f;
    const int arm = s.add_joint(n + "Arm", spine1, {0.17f * x, 0.15f, -0.02f});
    const int fore = s.add_joint(n + "ForeArm", arm, {0.28f * x, 0.0f, 0.0f});
    s.add_joint(n + "Hand", fore, {0.26f * x, -0.01f, 0.01f});
  }
  return s;
}

glm::quat random_rotation(std::mt19937& rng) {
  std::normal_distribution<float> g(0.0f, 1.0f);
  return glm::normalize(glm::quat(g(rng), g(rng), g(rng), g(rng)));
}

float quat_distance(const glm::quat& a, const glm::quat& b) {
  const glm::vec4 d(a.w - b.w, a.x - b.x, a.y - b.y, a.z - b.z);
  const glm::vec4 s(a.w + b.w, a.x + b.x, a.y + b.y, a.z + b.z);
  return std::min(glm::length(d), glm::length(s));
}

// The skeleton with joint j's frame turned by c[j]: o'_j = C_p^T o_j.
upe::Skeleton turned(const upe::Skeleton& s, const std::vector<glm::quat>& c) {
  upe::Skeleton t = s;
  for (std::size_t j = 0; j < s.parents.size(); ++j) {
    const int p = s.parents[j];
    if (p >= 0) t.rest_translations[j] = glm::conjugate(c[static_cast<std::size_t>(p)]) * s.rest_translations[j];
  }
  return t;
}

std::vector<glm::vec3> fk(const upe::Skeleton& s, const std::vector<glm::quat>& local, const glm::vec3& root) {
  std::vector<glm::vec3> pos(local.size());
  upe::FkJob job;
  job.skeleton = &s;
  job.local_rotations = local;
  job.root_translations = upe::Span<const glm::vec3>(&root, 1);
  job.world_positions = pos;
  const upe::Status st = job.run();
  INFO(std::string(st.message()));
  REQUIRE(st.is_ok());
  return pos;
}

upe::SkeletonMatch match(const upe::Skeleton& module, const upe::Skeleton& file) {
  upe::SkeletonMatch m;
  const upe::Status st = upe::match_skeleton(module, file, m);
  INFO(std::string(st.message()));
  REQUIRE(st.is_ok());
  return m;
}

upe::Skeleton renamed(upe::Skeleton s, const std::vector<std::string>& names) {
  REQUIRE(names.size() == s.names.size());
  s.names = names;
  return s;
}

}  // namespace

TEST_CASE("skeleton match: a skeleton matches itself") {
  const upe::Skeleton s = human();
  REQUIRE(upe::validate_skeleton(s).is_ok());
  const upe::SkeletonMatch m = match(s, s);
  CHECK(m.matches);
  CHECK(m.same_names);
  CHECK_FALSE(m.frames_differ);
  CHECK(m.why.empty());
  CHECK(m.worst_residual_deg < 0.1f);
  CHECK(m.largest_turn_deg < 0.1f);
  REQUIRE(m.c.size() == s.parents.size());
  for (const glm::quat& c : m.c) CHECK(quat_distance(c, glm::quat(1, 0, 0, 0)) < 1e-4f);
}

TEST_CASE("skeleton match: joint frames turned by random constants") {
  const upe::Skeleton module = human();
  const std::size_t n = module.parents.size();
  std::mt19937 rng(7u);
  for (int trial = 0; trial < 4; ++trial) {
    INFO("trial " << trial);
    std::vector<glm::quat> c(n);
    for (glm::quat& q : c) q = random_rotation(rng);
    const upe::Skeleton file = turned(module, c);
    const upe::SkeletonMatch m = match(module, file);
    CHECK(m.matches);
    CHECK(m.same_names);
    CHECK(m.frames_differ);
    CHECK(m.why.empty());
    CHECK(m.worst_residual_deg < 0.1f);
    REQUIRE(m.c.size() == n);
    // Joints with two or more children fix C_j completely.
    for (const char* name : {"Hips", "Spine1"}) {
      const std::size_t j = static_cast<std::size_t>(module.find(name));
      CHECK(quat_distance(m.c[j], c[j]) < 1e-4f);
    }
    // in_module_frames: the file's proportions in the module's frames, here
    // the module's own offsets. Children of a joint with one child are exact
    // (1e-5 m). Children of a branching joint carry the bias of the faint pull
    // towards the parent's C in match_skeleton's Wahba solve (weight 1e-4: up
    // to ~1.5e-4 rad on exact data, 2.4e-5 m on these bones), so they get an
    // angular tolerance of 2e-4 rad instead.
    const upe::Skeleton back = upe::in_module_frames(m, file);
    REQUIRE(back.parents == module.parents);
    std::vector<int> children(n, 0);
    for (const int p : module.parents)
      if (p >= 0) ++children[static_cast<std::size_t>(p)];
    for (std::size_t j = 1; j < n; ++j) {
      INFO(module.names[j]);
      const bool branching = children[static_cast<std::size_t>(module.parents[j])] >= 2;
      const float tol = branching ? 2e-4f * glm::length(module.rest_translations[j]) : 1e-5f;
      CHECK(glm::length(back.rest_translations[j] - module.rest_translations[j]) < tol);
    }
    CHECK(glm::length(back.rest_translations[0] - module.rest_translations[0]) < 1e-6f);
    // Poses: to_file_frames of module rotations puts every joint of the file
    // skeleton where FK of the module puts it.
    for (int pose = 0; pose < 5; ++pose) {
      std::vector<glm::quat> local(n);
      for (glm::quat& q : local) q = random_rotation(rng);
      const glm::vec3 root(0.3f * float(pose), 0.9f, -0.2f);
      std::vector<glm::quat> file_local = local;
      REQUIRE(upe::to_file_frames(m, module.parents, file_local).is_ok());
      const std::vector<glm::vec3> want = fk(module, local, root), got = fk(file, file_local, root);
      float worst = 0.0f;
      for (std::size_t j = 0; j < n; ++j) worst = std::max(worst, glm::length(got[j] - want[j]));
      CHECK(worst < 1e-4f);
      // The file's rotations really are in other frames.
      float moved = 0.0f;
      for (std::size_t j = 0; j < n; ++j) moved = std::max(moved, quat_distance(file_local[j], local[j]));
      CHECK(moved > 0.1f);
      std::vector<glm::quat> module_local = file_local;
      REQUIRE(upe::to_module_frames(m, module.parents, module_local).is_ok());
      float inv = 0.0f;
      for (std::size_t j = 0; j < n; ++j) inv = std::max(inv, quat_distance(module_local[j], local[j]));
      CHECK(inv < 1e-5f);
    }
  }
}

TEST_CASE("skeleton match: conversions check their sizes") {
  const upe::Skeleton s = human();
  const upe::SkeletonMatch m = match(s, s);
  std::vector<glm::quat> short_local(s.parents.size() - 1, glm::quat(1, 0, 0, 0));
  CHECK(upe::to_file_frames(m, s.parents, short_local).code() == upe::ErrorCode::size_mismatch);
  CHECK(upe::to_module_frames(m, s.parents, short_local).code() == upe::ErrorCode::size_mismatch);
  const std::vector<int> short_parents(s.parents.begin(), s.parents.end() - 1);
  CHECK(upe::to_file_frames(m, short_parents, short_local).code() == upe::ErrorCode::size_mismatch);
}

TEST_CASE("skeleton match: renamed joints for the same tree") {
  const upe::Skeleton module = human();
  SUBCASE("Mixamo names") {
    std::vector<std::string> names;
    for (const std::string& n : module.names) names.push_back("mixamorig:" + n);
    const upe::SkeletonMatch m = match(module, renamed(module, names));
    CHECK(m.matches);
    CHECK_FALSE(m.same_names);
    CHECK_FALSE(m.frames_differ);
    CHECK(m.why.empty());
  }
  SUBCASE("Unreal names, frames turned") {
    const std::vector<std::string> names = {"pelvis",     "thigh_l", "calf_l",     "foot_l",     "ball_l",
                                            "thigh_r",    "calf_r",  "foot_r",     "ball_r",     "spine_01",
                                            "spine_02",   "neck_01", "head",       "head_end",   "upperarm_l",
                                            "lowerarm_l", "hand_l",  "upperarm_r", "lowerarm_r", "hand_r"};
    std::mt19937 rng(11u);
    std::vector<glm::quat> c(module.parents.size());
    for (glm::quat& q : c) q = random_rotation(rng);
    const upe::Skeleton file = renamed(turned(module, c), names);
    const upe::SkeletonMatch m = match(module, file);
    CHECK(m.matches);
    CHECK_FALSE(m.same_names);
    CHECK(m.frames_differ);
    CHECK(m.why.empty());
  }
}

TEST_CASE("skeleton match: left and right swapped do not match") {
  const upe::Skeleton module = human();
  std::vector<std::string> names = module.names;
  for (std::string& n : names) {
    if (n.rfind("Left", 0) == 0)
      n = "Right" + n.substr(4);
    else if (n.rfind("Right", 0) == 0)
      n = "Left" + n.substr(5);
  }
  const upe::Skeleton file = renamed(module, names);
  const upe::SkeletonMatch m = match(module, file);
  CHECK_FALSE(m.matches);
  CHECK_FALSE(m.same_names);
  CHECK_FALSE(m.why.empty());
  // Same geometry: only the names can tell.
  const upe::SkeletonMatch g = match(module, renamed(module, module.names));
  CHECK(g.matches);
}

TEST_CASE("skeleton match: different rest shapes do not match") {
  const upe::Skeleton module = human();
  const std::size_t leg = static_cast<std::size_t>(module.find("LeftUpLeg"));
  const auto bend = [&](float deg) {
    upe::Skeleton s = module;
    // The hips' child LeftUpLeg turned about Z: its angle to RightUpLeg and
    // to Spine changes by `deg`.
    s.rest_translations[leg] = glm::angleAxis(glm::radians(deg), glm::vec3(0, 0, 1)) * module.rest_translations[leg];
    return s;
  };
  SUBCASE("40 degrees") {
    const upe::SkeletonMatch m = match(module, bend(40.0f));
    CHECK_FALSE(m.matches);
    CHECK_FALSE(m.why.empty());
    CHECK(m.worst_residual_deg > 15.0f);
  }
  SUBCASE("40 degrees, frames turned as well") {
    std::mt19937 rng(5u);
    std::vector<glm::quat> c(module.parents.size());
    for (glm::quat& q : c) q = random_rotation(rng);
    const upe::SkeletonMatch m = match(module, turned(bend(40.0f), c));
    CHECK_FALSE(m.matches);
    CHECK_FALSE(m.why.empty());
  }
  SUBCASE("3 degrees is within the tolerance") {
    const upe::SkeletonMatch m = match(module, bend(3.0f));
    CHECK(m.matches);
    CHECK(m.worst_residual_deg < 3.0f);
    CHECK(m.worst_residual_deg > 0.1f);
  }
}

TEST_CASE("skeleton match: a different tree does not match; invalid skeletons are errors") {
  const upe::Skeleton module = human();
  SUBCASE("an extra joint") {
    upe::Skeleton file = module;
    file.add_joint("LeftHandEnd", file.find("LeftHand"), {0.1f, 0.0f, 0.0f});
    const upe::SkeletonMatch m = match(module, file);
    CHECK_FALSE(m.matches);
    CHECK_FALSE(m.why.empty());
    const upe::SkeletonMatch r = match(file, module);
    CHECK_FALSE(r.matches);
  }
  SUBCASE("the same joint count, another tree") {
    upe::Skeleton file = module;
    file.parents[static_cast<std::size_t>(file.find("RightHand"))] = file.find("RightArm");
    REQUIRE(upe::validate_skeleton(file).is_ok());
    const upe::SkeletonMatch m = match(module, file);
    CHECK_FALSE(m.matches);
    CHECK_FALSE(m.why.empty());
  }
  SUBCASE("a parent cycle") {
    upe::Skeleton bad = module;
    bad.parents[1] = 2;  // LeftUpLeg <-> LeftLeg
    upe::SkeletonMatch m;
    const upe::Status a = upe::match_skeleton(module, bad, m);
    CHECK_FALSE(a.is_ok());
    CHECK_FALSE(m.matches);
    const upe::Status b = upe::match_skeleton(bad, module, m);
    CHECK_FALSE(b.is_ok());
    CHECK_FALSE(m.matches);
  }
  SUBCASE("an empty skeleton") {
    upe::SkeletonMatch m;
    CHECK_FALSE(upe::match_skeleton(module, upe::Skeleton{}, m).is_ok());
    CHECK_FALSE(upe::match_skeleton(upe::Skeleton{}, module, m).is_ok());
    CHECK_FALSE(upe::match_skeleton(upe::Skeleton{}, upe::Skeleton{}, m).is_ok());
    CHECK_FALSE(m.matches);
  }
}
