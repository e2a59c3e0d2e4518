// map_humanoid (include/upe/retarget/humanoid_map.hpp): every humanoid rig and
// BVH/ASF convention in tests/data maps with no map file to its committed,
// hand-checked tests/data/maps/<rig>.expected; renamed joints (no names at
// all) and a character turned to face -X give the same body map; Fox (a
// quadruped) and iP_greenman (no arms: hands hang off the body) get clear
// errors; hostile input gives a Status error.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#if UPE_TESTS_HAVE_GLTF  // tests/CMakeLists.txt: tinygltf found and linked
#include "gltf_skeleton.hpp"
#define UPE_HMAP_HAVE_GLTF 1
#endif
#include "upe/fk.hpp"
#include "upe/io/asf_amc.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/humanoid_map.hpp"

namespace {

std::string data(const std::string& rel) { return std::string(UPE_TEST_DATA_DIR) + "/" + rel; }

struct Posed {
  upe::Skeleton skeleton;
  std::vector<glm::vec3> world;
};

// BVH: FK of frame 0.
Posed load_bvh(const std::string& file) {
  Posed p;
  upe::Motion clip;
  const upe::Status st = upe::read_bvh_file(data("bvh/" + file), {}, p.skeleton, clip);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  p.world.resize(static_cast<std::size_t>(p.skeleton.joint_count()));
  upe::FkJob fk{&p.skeleton, 1, clip.frame_rotations(0), {&clip.root_translations[0], 1}, {}, p.world, {}};
  REQUIRE(fk.run().is_ok());
  return p;
}

Posed load_asf(const std::string& asf, const std::string& amc) {
  Posed p;
  upe::Motion clip;
  const upe::Status st = upe::read_asf_amc_files(data("asf_amc/" + asf), data("asf_amc/" + amc), {}, p.skeleton, clip);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  p.world.resize(static_cast<std::size_t>(p.skeleton.joint_count()));
  upe::FkJob fk{&p.skeleton, 1, clip.frame_rotations(0), {&clip.root_translations[0], 1}, {}, p.world, {}};
  REQUIRE(fk.run().is_ok());
  return p;
}

#ifdef UPE_HMAP_HAVE_GLTF
// glTF: FK of the skin's rest pose (the nodes' own TRS).
Posed load_glb(const std::string& file) {
  Posed p;
  tinygltf::Model model;
  REQUIRE(upe_test::gltf::load_glb(data("gltf/" + file), model).is_ok());
  upe_test::gltf::SkinSkeleton sk;
  const upe::Status st = upe_test::gltf::skeleton_from_skin(model, 0, sk);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  p.skeleton = sk.skeleton;
  p.world.resize(static_cast<std::size_t>(p.skeleton.joint_count()));
  upe::FkJob fk{&p.skeleton, 1, p.skeleton.rest_rotations, {}, p.skeleton.rest_translations, p.world, {}};
  REQUIRE(fk.run().is_ok());
  return p;
}
#endif

std::string trim(const std::string& s) {
  const std::size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const std::size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

// tests/data/maps/<name>.expected: `anchor = skeleton joint` lines, '#' comments.
std::map<std::string, std::string> read_expected(const std::string& name) {
  std::ifstream f(data("maps/" + name + ".expected"));
  REQUIRE_MESSAGE(f.good(), "missing tests/data/maps/" << name << ".expected");
  std::map<std::string, std::string> out;
  std::string line;
  while (std::getline(f, line)) {
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    const std::size_t eq = line.find('=');
    REQUIRE(eq != std::string::npos);
    const std::string a = trim(line.substr(0, eq));
    REQUIRE_MESSAGE(upe::anchor_joint_index(a) >= 0, a);
    out[a] = trim(line.substr(eq + 1));
  }
  return out;
}

std::map<std::string, std::string> as_names(const upe::Skeleton& s, const upe::JointMap& m) {
  std::map<std::string, std::string> out;
  for (int a = 0; a < upe::kAnchorJointCount; ++a)
    if (m.joint[a] >= 0) out[upe::kAnchorJointNames[a]] = s.names[static_cast<std::size_t>(m.joint[a])];
  return out;
}

// The mapping as anchor -> joint index (name-independent comparisons).
std::map<std::string, int> as_indices(const upe::JointMap& m, bool body_only) {
  static const char* kBody[] = {"pelvis",         "spine1",      "spine2",      "spine3",       "neck",
                                "head",           "left_hip",    "right_hip",   "left_knee",    "right_knee",
                                "left_ankle",     "right_ankle", "left_collar", "right_collar", "left_shoulder",
                                "right_shoulder", "left_elbow",  "right_elbow", "left_wrist",   "right_wrist"};
  std::map<std::string, int> out;
  if (body_only) {
    for (const char* a : kBody) out[a] = m[a];
  } else {
    for (int a = 0; a < upe::kAnchorJointCount; ++a) out[upe::kAnchorJointNames[a]] = m.joint[a];
  }
  return out;
}

void check_expected(const Posed& p, const std::string& name) {
  CAPTURE(name);
  upe::JointMap m;
  upe::HumanoidMapReport rep;
  const upe::Status st = upe::map_humanoid(p.skeleton, p.world, {}, m, &rep);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  const std::map<std::string, std::string> got = as_names(p.skeleton, m), want = read_expected(name);
  for (const auto& w : want) {
    const std::string anchor = w.first;
    CAPTURE(anchor);
    CHECK(got.count(anchor) == 1);
    if (got.count(anchor)) CHECK(got.at(anchor) == w.second);
  }
  for (const auto& g : got) {
    const std::string extra = g.first;
    CAPTURE(extra);
    CHECK(want.count(extra) == 1);
  }
  // Every mapped anchor says what decided it; unmapped ones say none.
  for (int a = 0; a < upe::kAnchorJointCount; ++a) CHECK((m.joint[a] >= 0) == (rep.signal[a] != upe::MapSignal::none));
}

upe::Skeleton renamed(const upe::Skeleton& s) {
  upe::Skeleton r = s;
  for (std::size_t j = 0; j < r.names.size(); ++j) r.names[j] = "joint_" + std::to_string(j);
  return r;
}

// World turned -90 degrees about Y: a character facing +Z now faces -X.
std::vector<glm::vec3> turned(const std::vector<glm::vec3>& w) {
  std::vector<glm::vec3> out;
  for (const glm::vec3& p : w) out.emplace_back(-p.z, p.y, p.x);
  return out;
}

void check_invariant(const Posed& p, const std::string& name) {
  CAPTURE(name);
  upe::JointMap named, anon, turn;
  REQUIRE(upe::map_humanoid(p.skeleton, p.world, {}, named).is_ok());
  const upe::Skeleton r = renamed(p.skeleton);
  const upe::Status st = upe::map_humanoid(r, p.world, {}, anon);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  CHECK(as_indices(anon, true) == as_indices(named, true));
  const std::vector<glm::vec3> w = turned(p.world);
  REQUIRE(upe::map_humanoid(p.skeleton, w, {}, turn).is_ok());
  CHECK(as_indices(turn, false) == as_indices(named, false));
  // Renamed and turned together: still the body.
  REQUIRE(upe::map_humanoid(r, w, {}, turn).is_ok());
  CHECK(as_indices(turn, true) == as_indices(named, true));
}

const char* kBvh[] = {"daz_acrnn_salsa_01", "daz_beemsoft_60_09", "fair1_dab",         "fair1_wave_hello",
                      "m21_walk",           "max_131_01",         "max_scaled_131_01", "mb2010_01_01"};

}  // namespace

TEST_CASE("humanoid map: every BVH and ASF convention matches its expected map") {
  for (const char* f : kBvh) check_expected(load_bvh(std::string(f) + ".bvh"), f);
  check_expected(load_asf("01.asf", "01_01_f600-618.amc"), "01");
  check_expected(load_asf("131-dance.asf", "131_04-dance_f100-119.amc"), "131-dance");
}

TEST_CASE("humanoid map: renamed joints and a character facing -X map the same (BVH, ASF)") {
  check_invariant(load_bvh("m21_walk.bvh"), "m21_walk");
  check_invariant(load_bvh("daz_acrnn_salsa_01.bvh"), "daz_acrnn_salsa_01");
  check_invariant(load_bvh("daz_beemsoft_60_09.bvh"), "daz_beemsoft_60_09");
  check_invariant(load_bvh("fair1_dab.bvh"), "fair1_dab");
  check_invariant(load_bvh("mb2010_01_01.bvh"), "mb2010_01_01");
  check_invariant(load_asf("01.asf", "01_01_f600-618.amc"), "01");
}

TEST_CASE("humanoid map: left and right come from the geometry, not from mirror names") {
  // Swap every L/R name of m21: the geometry still decides, so the map keeps
  // the same joints (now named the other way).
  Posed p = load_bvh("m21_walk.bvh");
  upe::JointMap before, after;
  REQUIRE(upe::map_humanoid(p.skeleton, p.world, {}, before).is_ok());
  for (std::string& n : p.skeleton.names) {
    if (n.compare(0, 4, "Left") == 0)
      n = "Right" + n.substr(4);
    else if (n.compare(0, 5, "Right") == 0)
      n = "Left" + n.substr(5);
  }
  REQUIRE(upe::map_humanoid(p.skeleton, p.world, {}, after).is_ok());
  CHECK(as_indices(after, false) == as_indices(before, false));
  CHECK(p.skeleton.names[static_cast<std::size_t>(after["left_knee"])] == "RightLeg");
}

TEST_CASE("humanoid map: overrides win and are validated") {
  const Posed p = load_bvh("m21_walk.bvh");
  upe::JointMap m;
  upe::HumanoidMapReport rep;
  const upe::JointNameOverride o[] = {{"left_wrist", "LeftHand_end"}, {"left_foot", ""}};
  REQUIRE(upe::map_humanoid(p.skeleton, p.world, o, m, &rep).is_ok());
  CHECK(p.skeleton.names[static_cast<std::size_t>(m["left_wrist"])] == "LeftHand_end");
  CHECK(rep.signal[upe::anchor_joint_index("left_wrist")] == upe::MapSignal::override_);
  CHECK(m["left_foot"] == -1);
  // Moving a joint to another anchor unmaps it where the structure had put it.
  const upe::JointNameOverride move[] = {{"spine2", "Spine1"}};
  REQUIRE(upe::map_humanoid(p.skeleton, p.world, move, m).is_ok());
  CHECK(m["spine3"] == -1);
  CHECK(p.skeleton.names[static_cast<std::size_t>(m["spine2"])] == "Spine1");
  const upe::JointNameOverride bad1[] = {{"left_wristt", "LeftHand"}};
  CHECK(upe::map_humanoid(p.skeleton, p.world, bad1, m).code() == upe::ErrorCode::unknown_joint);
  const upe::JointNameOverride bad2[] = {{"left_wrist", "NoSuchJoint"}};
  CHECK(upe::map_humanoid(p.skeleton, p.world, bad2, m).code() == upe::ErrorCode::unknown_joint);
  const upe::JointNameOverride dup[] = {{"left_wrist", "Head"}, {"right_wrist", "Head"}};
  CHECK(upe::map_humanoid(p.skeleton, p.world, dup, m).code() == upe::ErrorCode::invalid_argument);
  const upe::JointNameOverride unmap[] = {{"head", ""}};
  const upe::Status st = upe::map_humanoid(p.skeleton, p.world, unmap, m);
  CHECK(st.code() == upe::ErrorCode::unknown_joint);
  CHECK(std::string(st.message()).find("head") != std::string::npos);
}

TEST_CASE("humanoid map: hostile input is a Status error") {
  upe::JointMap m;
  const upe::Skeleton empty;
  CHECK(upe::map_humanoid(empty, {}, {}, m).code() == upe::ErrorCode::invalid_argument);
  Posed p = load_bvh("m21_walk.bvh");
  // Parent cycle (1 -> 2 -> 1).
  upe::Skeleton cyc = p.skeleton;
  cyc.parents[1] = 2;
  cyc.parents[2] = 1;
  upe::Status st = upe::map_humanoid(cyc, p.world, {}, m);
  CHECK(st.code() == upe::ErrorCode::bad_skeleton);
  // NaN position.
  std::vector<glm::vec3> w = p.world;
  w[3].y = std::nanf("");
  st = upe::map_humanoid(p.skeleton, w, {}, m);
  CHECK(st.code() == upe::ErrorCode::non_finite);
  CHECK(std::string(st.message()).find("LeftFoot") != std::string::npos);
  // Wrong size.
  w = p.world;
  w.pop_back();
  CHECK(upe::map_humanoid(p.skeleton, w, {}, m).code() == upe::ErrorCode::size_mismatch);
  // Inconsistent arrays.
  upe::Skeleton bad = p.skeleton;
  bad.names.pop_back();
  CHECK(!upe::map_humanoid(bad, p.world, {}, m).is_ok());
  // Flat (no vertical extent), a single joint, a lone chain: errors, no crash.
  std::vector<glm::vec3> flat(p.world.size(), glm::vec3(0.0f));
  CHECK(!upe::map_humanoid(p.skeleton, flat, {}, m).is_ok());
  upe::Skeleton one;
  one.add_joint("root", -1, glm::vec3(0.0f));
  const glm::vec3 o1[] = {glm::vec3(0.0f)};
  CHECK(!upe::map_humanoid(one, o1, {}, m).is_ok());
  upe::Skeleton chain;
  std::vector<glm::vec3> cw;
  for (int j = 0; j < 5; ++j) {
    chain.add_joint("j" + std::to_string(j), j - 1, glm::vec3(0.0f, 0.3f, 0.0f));
    cw.emplace_back(0.0f, 0.3f * static_cast<float>(j), 0.0f);
  }
  st = upe::map_humanoid(chain, cw, {}, m);
  CHECK(st.code() == upe::ErrorCode::bad_skeleton);
  CHECK(std::string(st.message()).find("not a biped") != std::string::npos);
  // Untouched output on error.
  CHECK(m.mapped_count() == 0);
}

#ifdef UPE_HMAP_HAVE_GLTF
TEST_CASE("humanoid map: every humanoid glTF character matches its expected map") {
  for (const char* f : {"CesiumMan", "RiggedFigure", "Quaternius_Robot", "Quaternius_Wizard", "Stamenov_girl"})
    check_expected(load_glb(std::string(f) + ".glb"), f);
}

TEST_CASE("humanoid map: glTF renamed and turned; helpers reported") {
  check_invariant(load_glb("CesiumMan.glb"), "CesiumMan");
  check_invariant(load_glb("Quaternius_Robot.glb"), "Quaternius_Robot");
  check_invariant(load_glb("Stamenov_girl.glb"), "Stamenov_girl");
  const Posed robot = load_glb("Quaternius_Robot.glb");
  upe::JointMap m;
  upe::HumanoidMapReport rep;
  REQUIRE(upe::map_humanoid(robot.skeleton, robot.world, {}, m, &rep).is_ok());
  std::vector<std::string> helpers;
  for (const upe::HumanoidHelperJoint& h : rep.helpers)
    helpers.push_back(robot.skeleton.names[static_cast<std::size_t>(h.joint)]);
  CHECK(helpers == std::vector<std::string>{"Bone", "PoleTarget.L", "PoleTarget.R"});
  CHECK(rep.signal[upe::anchor_joint_index("pelvis")] == upe::MapSignal::structure);
  CHECK(rep.signal[upe::anchor_joint_index("left_ankle")] == upe::MapSignal::geometry);  // the detached foot
  CHECK(!rep.sides_from_names);
  const Posed girl = load_glb("Stamenov_girl.glb");
  REQUIRE(upe::map_humanoid(girl.skeleton, girl.world, {}, m, &rep).is_ok());
  int extra_roots = 0;
  for (const upe::HumanoidHelperJoint& h : rep.helpers) extra_roots += std::string(h.kind) == "extra root";
  CHECK(extra_roots == 4);  // IKLegPole/IKLegTarget .L/.R
}

TEST_CASE("humanoid map: Fox is not a biped; iP_greenman has no arms") {
  upe::JointMap m;
  const Posed fox = load_glb("Fox.glb");
  upe::Status st = upe::map_humanoid(fox.skeleton, fox.world, {}, m);
  CHECK(st.code() == upe::ErrorCode::bad_skeleton);
  CHECK(std::string(st.message()).find("not a biped") != std::string::npos);
  // iP_greenman: a body with hands attached to it (hand_L/R, one joint each)
  // and legs that stick out sideways (hip_L -> leg_L rises): no limb goes
  // down from a pelvis and no arm has shoulder, elbow and wrist, so the map
  // is refused with a clear error rather than a partial, wrong one.
  const Posed green = load_glb("iP_greenman.glb");
  st = upe::map_humanoid(green.skeleton, green.world, {}, m);
  CHECK(st.code() == upe::ErrorCode::bad_skeleton);
  CHECK(std::string(st.message()).find("not a biped") != std::string::npos);
}
#endif
