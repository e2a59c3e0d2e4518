// FK against glTF: upe::FkJob on skeletons built from real glTF skins, compared
// with the world transforms of the glTF node tree (a glm 4x4 chain, scale
// included), at rest and at every keyframe time of every animation.
// Assets: tests/data/gltf/*.glb (copied from shared/data/gltf_characters).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>

#include "gltf_skeleton.hpp"
#include "upe/fk.hpp"

namespace {

namespace g = upe_test::gltf;

// Position error, relative to the character's size (rest-pose joint bounding
// box diagonal). Rotation error in radians.
constexpr double kPosTolRel = 1e-4;
constexpr double kRotTolRad = 1e-4;

std::string asset_path(const char* file) { return std::string(UPE_TEST_DATA_DIR) + "/gltf/" + file; }

// Rotation part of a world matrix, scale divided out per column.
glm::dquat matrix_rotation(const glm::dmat4& m) {
  const glm::dmat3 r(glm::normalize(glm::dvec3(m[0])), glm::normalize(glm::dvec3(m[1])),
                     glm::normalize(glm::dvec3(m[2])));
  return glm::normalize(glm::quat_cast(r));
}

// Angle of the rotation between two (re-normalised) quaternions; atan2 keeps it
// accurate near zero, where acos of a dot product loses half the digits.
double angle_between(glm::dquat a, glm::dquat b) {
  const glm::dquat d = glm::conjugate(glm::normalize(a)) * glm::normalize(b);
  return 2.0 * std::atan2(glm::length(glm::dvec3(d.x, d.y, d.z)), std::abs(d.w));
}

struct Errors {
  double pos = 0.0;  // absolute, model units
  double rot = 0.0;  // radians
  void add(const Errors& e) {
    pos = std::max(pos, e.pos);
    rot = std::max(rot, e.rot);
  }
};

// Compares one pose of upe FK output with the reference world matrices.
Errors compare_pose(const g::SkinSkeleton& sk, const std::vector<glm::dmat4>& world, const glm::vec3* pos,
                    const glm::quat* rot) {
  Errors e;
  for (std::size_t j = 0; j < sk.joint_nodes.size(); ++j) {
    const glm::dmat4& w = world[static_cast<std::size_t>(sk.joint_nodes[j])];
    e.pos = std::max(e.pos, glm::length(glm::dvec3(pos[j]) - glm::dvec3(w[3])));
    const glm::dquat q(static_cast<double>(rot[j].w), static_cast<double>(rot[j].x), static_cast<double>(rot[j].y),
                       static_cast<double>(rot[j].z));
    e.rot = std::max(e.rot, angle_between(q, matrix_rotation(w)));
  }
  return e;
}

struct Character {
  const char* file;
  int joints;      // skin joint count (shared/data/README.md section 2)
  int animations;  // animation count
};

void check_character(const Character& c) {
  tinygltf::Model model;
  const upe::Status loaded = g::load_glb(asset_path(c.file), model);
  REQUIRE_MESSAGE(loaded.is_ok(), (std::string(c.file) + ": " + loaded.message()));
  REQUIRE(!model.skins.empty());

  g::SkinSkeleton sk;
  const upe::Status built = g::skeleton_from_skin(model, 0, sk);
  REQUIRE_MESSAGE(built.is_ok(), std::string(built.message()));
  const upe::Skeleton& s = sk.skeleton;
  const int n = s.joint_count();
  CHECK(n == c.joints);
  CHECK(static_cast<int>(model.animations.size()) == c.animations);
  int roots = 0;
  for (int p : s.parents) roots += p < 0 ? 1 : 0;

  // --- rest pose: the skeleton's own rest values, no local translations given.
  const std::vector<glm::dmat4> rest_world = g::world_matrices(model, g::rest_locals(model));
  glm::dvec3 lo(1e300), hi(-1e300);
  for (int node : sk.joint_nodes) {
    const glm::dvec3 p(rest_world[static_cast<std::size_t>(node)][3]);
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  const double size = glm::length(hi - lo);
  REQUIRE(size > 0.0);

  std::vector<glm::quat> local(static_cast<std::size_t>(n));
  std::vector<glm::vec3> pos(static_cast<std::size_t>(n));
  std::vector<glm::quat> rot(static_cast<std::size_t>(n));
  REQUIRE(upe::rest_local_rotations(s, local).is_ok());
  upe::FkJob rest_job;
  rest_job.skeleton = &s;
  rest_job.local_rotations = local;
  rest_job.world_positions = pos;
  rest_job.world_rotations = rot;
  REQUIRE(rest_job.run().is_ok());
  const Errors rest = compare_pose(sk, rest_world, pos.data(), rot.data());
  CHECK(rest.pos / size <= kPosTolRel);
  CHECK(rest.rot <= kRotTolRad);

  // The comparison can fail: turning joint 0 by 0.05 rad must be seen.
  local[0] = local[0] * upe::quat_from_axis_angle({1, 0, 0}, 0.05f);
  REQUIRE(rest_job.run().is_ok());
  const Errors perturbed = compare_pose(sk, rest_world, pos.data(), rot.data());
  CHECK(perturbed.rot > kRotTolRad);
  if (n > 1) CHECK(perturbed.pos / size > kPosTolRel);

  // Bind pose (inverse bind matrices) vs node rest pose: informational only.
  // bind_pos: max joint position difference / size; bind_local: max angle
  // (rad) between a joint's local rotation in the bind pose and at rest.
  double bind_pos = -1.0, bind_local = -1.0;
  {
    std::vector<float> ibm;
    int comps = 0;
    const tinygltf::Skin& skin = model.skins[0];
    if (skin.inverseBindMatrices >= 0 && g::read_floats(model, skin.inverseBindMatrices, ibm, comps).is_ok() &&
        comps == 16 && ibm.size() == skin.joints.size() * 16) {
      std::vector<glm::dmat4> bind(model.nodes.size(), glm::dmat4(1.0));
      for (std::size_t k = 0; k < skin.joints.size(); ++k) {
        glm::dmat4 m;
        for (int e = 0; e < 16; ++e) glm::value_ptr(m)[e] = static_cast<double>(ibm[k * 16 + static_cast<size_t>(e)]);
        bind[static_cast<std::size_t>(skin.joints[k])] = glm::inverse(m);
      }
      bind_pos = bind_local = 0.0;
      for (int j = 0; j < n; ++j) {
        const std::size_t node = static_cast<std::size_t>(sk.joint_nodes[static_cast<std::size_t>(j)]);
        bind_pos = std::max(bind_pos, glm::length(glm::dvec3(bind[node][3]) - glm::dvec3(rest_world[node][3])) / size);
        const int p = s.parents[static_cast<std::size_t>(j)];
        if (p < 0) continue;
        const std::size_t pnode = static_cast<std::size_t>(sk.joint_nodes[static_cast<std::size_t>(p)]);
        const glm::dquat lb = matrix_rotation(glm::inverse(bind[pnode]) * bind[node]);
        const glm::dquat lr = matrix_rotation(glm::inverse(rest_world[pnode]) * rest_world[node]);
        bind_local = std::max(bind_local, angle_between(lb, lr));
      }
    }
  }

  // --- animations: every keyframe time of every channel, one batch per animation.
  Errors anim_err;
  int frames = 0, skipped = 0;
  std::string skip_reasons;
  const std::vector<g::NodeLocal> rest_locals = g::rest_locals(model);
  for (int a = 0; a < static_cast<int>(model.animations.size()); ++a) {
    std::vector<float> times;
    REQUIRE(g::keyframe_times(model, a, times).is_ok());
    CHECK(!times.empty());
    std::vector<glm::quat> batch_q;
    std::vector<glm::vec3> batch_t, batch_root;
    std::vector<std::vector<glm::dmat4>> worlds;
    for (float t : times) {
      std::vector<g::NodeLocal> locals = rest_locals;
      const upe::Status sampled = g::sample_animation(model, a, t, locals);
      REQUIRE_MESSAGE(sampled.is_ok(), (std::string("animation ") + std::to_string(a) + " t=" + std::to_string(t) +
                                        ": " + sampled.message()));
      std::vector<glm::quat> q(static_cast<std::size_t>(n));
      std::vector<glm::vec3> tr(static_cast<std::size_t>(n));
      const upe::Status in = g::fk_inputs(model, sk, locals, q, tr);
      if (!in) {  // e.g. a non-uniform scale: upe's FK is rigid
        if (skipped++ == 0) skip_reasons = in.message();
        continue;
      }
      batch_q.insert(batch_q.end(), q.begin(), q.end());
      batch_t.insert(batch_t.end(), tr.begin(), tr.end());
      batch_root.push_back(tr[0]);
      worlds.push_back(g::world_matrices(model, locals));
    }
    const int b = static_cast<int>(worlds.size());
    if (b == 0) continue;
    std::vector<glm::vec3> bpos(batch_t.size());
    std::vector<glm::quat> brot(batch_q.size());
    upe::FkJob job;
    job.skeleton = &s;
    job.batch = b;
    job.local_rotations = batch_q;
    job.local_translations = batch_t;
    job.root_translations = batch_root;  // same values as joint 0's local translation
    job.world_positions = bpos;
    job.world_rotations = brot;
    const upe::Status ran = job.run();
    REQUIRE_MESSAGE(ran.is_ok(), std::string(ran.message()));
    for (int f = 0; f < b; ++f) {
      const std::size_t base = static_cast<std::size_t>(f) * static_cast<std::size_t>(n);
      anim_err.add(compare_pose(sk, worlds[static_cast<std::size_t>(f)], bpos.data() + base, brot.data() + base));
    }
    frames += b;
  }

  char line[512];
  std::snprintf(line, sizeof(line),
                "%s: %d joints (%d roots, %d folded non-joint ancestors, joint 0 '%s'), size %.4g; rest: pos err %.3g "
                "(rel %.3g), rot err %.3g rad; %d animations, %d keyframe poses compared, %d skipped; anim: pos err "
                "%.3g (rel %.3g), rot err %.3g rad; bind vs rest: pos (rel) %.3g, local rot %.3g rad",
                c.file, n, roots, sk.folded_root_ancestors, s.names[0].c_str(), size, rest.pos, rest.pos / size,
                rest.rot, static_cast<int>(model.animations.size()), frames, skipped, anim_err.pos, anim_err.pos / size,
                anim_err.rot, bind_pos, bind_local);
  MESSAGE(std::string(line));
  if (skipped > 0) MESSAGE((std::string(c.file) + ": skipped frames, first reason: " + skip_reasons));
  CHECK(frames > 0);
  CHECK(skipped == 0);
  CHECK(anim_err.pos / size <= kPosTolRel);
  CHECK(anim_err.rot <= kRotTolRad);
}

}  // namespace

TEST_CASE("FK against glTF: CesiumMan") { check_character({"CesiumMan.glb", 19, 1}); }
TEST_CASE("FK against glTF: RiggedFigure") { check_character({"RiggedFigure.glb", 19, 1}); }
TEST_CASE("FK against glTF: RiggedSimple") { check_character({"RiggedSimple.glb", 2, 1}); }
TEST_CASE("FK against glTF: Fox (quadruped)") { check_character({"Fox.glb", 24, 3}); }
TEST_CASE("FK against glTF: Quaternius_Wizard") { check_character({"Quaternius_Wizard.glb", 32, 11}); }
TEST_CASE("FK against glTF: Quaternius_Robot") { check_character({"Quaternius_Robot.glb", 43, 14}); }
TEST_CASE("FK against glTF: Stamenov_girl") { check_character({"Stamenov_girl.glb", 23, 2}); }
TEST_CASE("FK against glTF: iP_greenman") { check_character({"iP_greenman.glb", 12, 4}); }

// ---- The helper on hand-made models: the assets above only use LINEAR, no
// scale on ancestors and no matrix joints, so those paths are checked here.
namespace {

// Appends `values` to buffer 0 and returns an accessor on them.
int add_accessor(tinygltf::Model& m, const std::vector<float>& values, int type) {
  if (m.buffers.empty()) m.buffers.emplace_back();
  std::vector<unsigned char>& data = m.buffers[0].data;
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = data.size();
  view.byteLength = values.size() * sizeof(float);
  data.resize(data.size() + view.byteLength);
  std::memcpy(data.data() + view.byteOffset, values.data(), view.byteLength);
  m.bufferViews.push_back(view);
  tinygltf::Accessor a;
  a.bufferView = static_cast<int>(m.bufferViews.size()) - 1;
  a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  a.type = type;
  a.count = values.size() / static_cast<std::size_t>(g::component_count(type));
  m.accessors.push_back(a);
  return static_cast<int>(m.accessors.size()) - 1;
}

void add_channel(tinygltf::Model& m, const std::vector<float>& times, const std::vector<float>& values,
                 const char* path, const char* interpolation) {
  if (m.animations.empty()) m.animations.emplace_back();
  tinygltf::AnimationSampler s;
  s.input = add_accessor(m, times, TINYGLTF_TYPE_SCALAR);
  s.output = add_accessor(m, values, std::string(path) == "rotation" ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3);
  s.interpolation = interpolation;
  m.animations[0].samplers.push_back(s);
  tinygltf::AnimationChannel c;
  c.sampler = static_cast<int>(m.animations[0].samplers.size()) - 1;
  c.target_node = 0;
  c.target_path = path;
  m.animations[0].channels.push_back(c);
}

void check_near(const glm::vec3& a, const glm::vec3& b, float tol = 1e-5f) { CHECK(glm::length(a - b) <= tol); }

}  // namespace

TEST_CASE("gltf helper: LINEAR, STEP and CUBICSPLINE sampling") {
  tinygltf::Model m;
  m.nodes.emplace_back();
  const float c45 = std::cos(0.25f * 3.14159265f), s45 = std::sin(0.25f * 3.14159265f);
  SUBCASE("LINEAR: lerp translations, slerp rotations, clamp outside the keys") {
    add_channel(m, {0, 1, 2}, {0, 0, 0, 2, 0, 0, 2, 4, 0}, "translation", "LINEAR");
    // 0 -> 90 degrees about Y (x, y, z, w); the second key is given as -q (same rotation).
    add_channel(m, {0.5f, 1.5f}, {0, 0, 0, 1, 0, -std::sqrt(0.5f), 0, -std::sqrt(0.5f)}, "rotation", "LINEAR");
    std::vector<float> times;
    REQUIRE(g::keyframe_times(m, 0, times).is_ok());
    CHECK(times == std::vector<float>{0, 0.5f, 1, 1.5f, 2});
    std::vector<g::NodeLocal> l = g::rest_locals(m);
    REQUIRE(g::sample_animation(m, 0, 0.5f, l).is_ok());
    check_near(l[0].t, {1, 0, 0});
    REQUIRE(g::sample_animation(m, 0, 1.0f, l).is_ok());  // halfway: 45 degrees, the short way
    CHECK(std::abs(std::abs(l[0].q.w) - std::cos(3.14159265f / 8)) < 1e-5f);
    CHECK(std::abs(std::abs(l[0].q.y) - std::sin(3.14159265f / 8)) < 1e-5f);
    REQUIRE(g::sample_animation(m, 0, 5.0f, l).is_ok());
    check_near(l[0].t, {2, 4, 0});
    REQUIRE(g::sample_animation(m, 0, -1.0f, l).is_ok());
    check_near(l[0].t, {0, 0, 0});
    CHECK(std::abs(l[0].q.w - 1.0f) < 1e-6f);
  }
  SUBCASE("STEP holds the previous key") {
    add_channel(m, {0, 1, 2}, {0, 0, 0, 2, 0, 0, 2, 4, 0}, "translation", "STEP");
    std::vector<g::NodeLocal> l = g::rest_locals(m);
    REQUIRE(g::sample_animation(m, 0, 1.9f, l).is_ok());
    check_near(l[0].t, {2, 0, 0});
    REQUIRE(g::sample_animation(m, 0, 2.0f, l).is_ok());
    check_near(l[0].t, {2, 4, 0});
  }
  SUBCASE("CUBICSPLINE: the value at a key, Hermite in between") {
    // Per key: in-tangent, value, out-tangent.
    add_channel(m, {0, 1}, {9, 9, 9, 0, 0, 0, 0, 0, 0, /**/ 0, 0, 0, 2, 0, 0, 7, 7, 7}, "translation", "CUBICSPLINE");
    add_channel(m, {0, 1}, {0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, /**/ 0, 0, 0, 0, 0, s45, 0, c45, 0, 0, 0, 0},
                "rotation", "CUBICSPLINE");
    std::vector<g::NodeLocal> l = g::rest_locals(m);
    REQUIRE(g::sample_animation(m, 0, 1.0f, l).is_ok());
    check_near(l[0].t, {2, 0, 0});  // the value, not a tangent
    CHECK(std::abs(l[0].q.y - s45) < 1e-6f);
    REQUIRE(g::sample_animation(m, 0, 0.5f, l).is_ok());
    check_near(l[0].t, {1, 0, 0});  // zero tangents inside: h00 = h01 = 1/2
  }
}

TEST_CASE("gltf helper: folded ancestors, matrix joints and uniform scale match the 4x4 chain") {
  // armature (matrix: scale 2, 90 degrees about X, offset) -> hips (scale 0.5) -> mesh-less group -> spine
  tinygltf::Model m;
  m.nodes.resize(4);
  const glm::mat4 arm = glm::translate(glm::mat4(1.0f), glm::vec3(1, 2, 3)) *
                        glm::rotate(glm::mat4(1.0f), 1.5707963f, glm::vec3(1, 0, 0)) *
                        glm::scale(glm::mat4(1.0f), glm::vec3(2.0f));
  m.nodes[0].matrix.assign(glm::value_ptr(arm), glm::value_ptr(arm) + 16);
  m.nodes[0].children = {1};
  m.nodes[1].name = "hips";
  m.nodes[1].translation = {0, 1, 0};
  m.nodes[1].rotation = {0, std::sqrt(0.5), 0, std::sqrt(0.5)};
  m.nodes[1].scale = {0.5, 0.5, 0.5};
  m.nodes[1].children = {2};
  m.nodes[2].translation = {0, 0, 1};  // not a joint: folded into spine
  m.nodes[2].rotation = {std::sqrt(0.5), 0, 0, std::sqrt(0.5)};
  m.nodes[2].children = {3};
  m.nodes[3].name = "spine";
  m.nodes[3].translation = {0, 3, 0};
  m.skins.emplace_back();
  m.skins[0].joints = {3, 1};  // listed child first: the builder must reorder

  g::SkinSkeleton sk;
  const upe::Status st = g::skeleton_from_skin(m, 0, sk);
  REQUIRE_MESSAGE(st.is_ok(), std::string(st.message()));
  REQUIRE(sk.skeleton.joint_count() == 2);
  CHECK(sk.skeleton.names[0] == "hips");
  CHECK(sk.skeleton.parents[1] == 0);
  CHECK(sk.folded_nodes[1] == std::vector<int>{2});

  std::vector<glm::quat> local(2);
  std::vector<glm::vec3> pos(2);
  REQUIRE(upe::rest_local_rotations(sk.skeleton, local).is_ok());
  upe::FkJob job;
  job.skeleton = &sk.skeleton;
  job.local_rotations = local;
  job.world_positions = pos;
  REQUIRE(job.run().is_ok());
  const std::vector<glm::dmat4> w = g::world_matrices(m, g::rest_locals(m));
  check_near(pos[0], glm::vec3(w[1][3]));
  check_near(pos[1], glm::vec3(w[3][3]));

  SUBCASE("a non-uniform scale is refused with a message") {
    m.nodes[2].scale = {1, 2, 1};
    const upe::Status bad = g::skeleton_from_skin(m, 0, sk);
    CHECK(bad.code() == upe::ErrorCode::invalid_argument);
    CHECK(std::string(bad.message()).find("non-uniform") != std::string::npos);
  }
}
