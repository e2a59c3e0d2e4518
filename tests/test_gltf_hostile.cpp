// Hostile glTF input (issue 16, "Bad input"): the glTF loaders
// (tests/gltf_skeleton.hpp load_glb_bytes / skeleton_from_skin and
// examples/gltf_character.hpp load_gltf_character, used by upe-retarget)
// give a clear upe::Status error, never a crash or a hang: no skin, a skin
// with no joints or thousands of them, joints listed twice or out of range,
// a node hierarchy that is not a tree, bad inverse bind matrices, NaN
// transforms, truncated and corrupted .glb bytes. The bad files are built
// here from tests/data/gltf/RiggedSimple.glb and CesiumMan.glb.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "../examples/gltf_character.hpp"
#include "gltf_skeleton.hpp"
#include "upe/retarget/joint_map.hpp"

namespace {

namespace g = upe_test::gltf;

std::string asset(const char* file) { return std::string(UPE_TEST_DATA_DIR) + "/gltf/" + file; }

tinygltf::Model load_model(const char* file) {
  tinygltf::Model m;
  const upe::Status st = g::load_glb(asset(file), m);
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  return m;
}

std::vector<unsigned char> file_bytes(const char* file) {
  std::vector<unsigned char> b;
  REQUIRE(g::read_file_bytes(asset(file), b).is_ok());
  return b;
}

// skeleton_from_skin on skin 0; returns the status (the message is checked by the caller).
upe::Status skin0(const tinygltf::Model& m) {
  g::SkinSkeleton s;
  return g::skeleton_from_skin(m, 0, s);
}

void check_error(const upe::Status& st, const char* needle) {
  CHECK_FALSE(st.is_ok());
  INFO("message: " << std::string(st.message()) << ", expected to contain: " << std::string(needle));
  CHECK(std::string(st.message()).find(needle) != std::string::npos);
}

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The model written as .glb bytes (tinygltf's writer).
std::vector<unsigned char> to_glb(tinygltf::Model m) {
  tinygltf::TinyGLTF w;
  std::ostringstream os;
  REQUIRE(w.WriteGltfSceneToStream(&m, os, false, true));
  const std::string s = os.str();
  return std::vector<unsigned char>(s.begin(), s.end());
}

}  // namespace

TEST_CASE("gltf hostile: the shipped files load (the checks reject nothing real)") {
  for (const char* f : {"RiggedSimple.glb", "RiggedFigure.glb", "CesiumMan.glb", "Fox.glb", "Stamenov_girl.glb",
                        "iP_greenman.glb", "Quaternius_Robot.glb", "Quaternius_Wizard.glb"}) {
    CAPTURE(f);
    upe_example::GltfCharacter ch;
    const upe::Status st = upe_example::load_gltf_character(asset(f), ch);
    CHECK_MESSAGE(st.is_ok(), st.message());
  }
}

TEST_CASE("gltf hostile: no skin, no joints, joints out of range or listed twice") {
  tinygltf::Model m = load_model("RiggedSimple.glb");
  {
    upe_example::GltfCharacter ch;
    ch.model = m;
    ch.model.skins.clear();
    check_error(upe_example::gltf_character_from_model(ch, "noskin.glb"), "has no skin");
    CHECK(upe_example::gltf_character_from_model(ch, "noskin.glb").code() == upe::ErrorCode::bad_skeleton);
    g::SkinSkeleton s;
    check_error(g::skeleton_from_skin(ch.model, 0, s), "skin 0 does not exist");
  }
  {
    tinygltf::Model b = m;
    b.skins[0].joints.clear();
    check_error(skin0(b), "has no joints");
  }
  {
    tinygltf::Model b = m;
    b.skins[0].joints.push_back(static_cast<int>(b.nodes.size()) + 7);
    check_error(skin0(b), "does not exist");
    b.skins[0].joints.back() = -3;
    check_error(skin0(b), "does not exist");
  }
  {
    tinygltf::Model b = m;
    b.skins[0].joints.push_back(b.skins[0].joints[0]);
    check_error(skin0(b), "twice");
  }
  {  // a joint that no scene root reaches is caught as well (it is on a cycle: see below)
    tinygltf::Model b = m;
    b.skins[0].inverseBindMatrices = -1;  // legal: identity bind matrices
    CHECK(skin0(b).is_ok());
  }
}

TEST_CASE("gltf hostile: a node hierarchy that is not a tree") {
  const tinygltf::Model m = load_model("RiggedSimple.glb");
  const int j0 = m.skins[0].joints[0], j1 = m.skins[0].joints[1];
  {  // the child joint is also the parent of its parent: a cycle
    tinygltf::Model b = m;
    b.nodes[static_cast<std::size_t>(j1)].children.push_back(j0);
    const upe::Status st = skin0(b);
    CHECK_FALSE(st.is_ok());
    CHECK(st.code() == upe::ErrorCode::bad_skeleton);
    INFO(st.message());
    CHECK((std::string(st.message()).find("cycle") != std::string::npos ||
           std::string(st.message()).find("two parents") != std::string::npos));
  }
  {  // a pure cycle with no root, not connected to the scene
    tinygltf::Model b = m;
    b.nodes.emplace_back();
    b.nodes.emplace_back();
    const int a = static_cast<int>(b.nodes.size()) - 2, c = a + 1;
    b.nodes[static_cast<std::size_t>(a)].children = {c};
    b.nodes[static_cast<std::size_t>(c)].children = {a};
    b.skins[0].joints.push_back(a);
    check_error(skin0(b), "cycle");
  }
  {
    tinygltf::Model b = m;
    b.nodes[static_cast<std::size_t>(j1)].children.push_back(j1);
    check_error(skin0(b), "its own child");
  }
  {  // one node, two parents
    tinygltf::Model b = m;
    b.nodes.emplace_back();
    const int extra = static_cast<int>(b.nodes.size()) - 1;
    b.nodes[static_cast<std::size_t>(j0)].children.push_back(extra);
    b.nodes[static_cast<std::size_t>(j1)].children.push_back(extra);
    check_error(skin0(b), "two parents");
  }
  {
    tinygltf::Model b = m;
    b.nodes[static_cast<std::size_t>(j1)].children.push_back(100000);
    check_error(skin0(b), "does not exist");
    // The reference helpers used by the other tests survive it too.
    CHECK(g::node_parents(b).size() == b.nodes.size());
    CHECK(g::world_matrices(b, g::rest_locals(b)).size() == b.nodes.size());
  }
}

TEST_CASE("gltf hostile: thousands of joints are too_many_joints; the maximum loads") {
  auto chain = [](int n) {
    tinygltf::Model m;
    m.nodes.resize(static_cast<std::size_t>(n));
    tinygltf::Skin skin;
    for (int i = 0; i < n; ++i) {
      tinygltf::Node& nd = m.nodes[static_cast<std::size_t>(i)];
      nd.name = "j" + std::to_string(i);
      nd.translation = {0.0, 0.01, 0.0};
      if (i + 1 < n) nd.children = {i + 1};
      skin.joints.push_back(i);
    }
    m.skins.push_back(skin);
    return m;
  };
  {
    const upe::Status st = skin0(chain(5000));
    CHECK(st.code() == upe::ErrorCode::too_many_joints);
    check_error(st, "5000 joints");
  }
  {
    g::SkinSkeleton s;
    const upe::Status st = g::skeleton_from_skin(chain(upe::Skeleton::kMaxJoints), 0, s);
    CHECK_MESSAGE(st.is_ok(), st.message());
    CHECK(s.skeleton.joint_count() == upe::Skeleton::kMaxJoints);
    upe::JointMap map;
    CHECK_FALSE(upe::map_joints_by_name(s.skeleton, {}, map).is_ok());  // a chain is no humanoid: an error
  }
  {  // many joints in a deep chain through the writer-facing loader too
    upe_example::GltfCharacter ch;
    ch.model = chain(upe::Skeleton::kMaxJoints + 1);
    CHECK(upe_example::gltf_character_from_model(ch, "chain.glb").code() == upe::ErrorCode::too_many_joints);
  }
}

TEST_CASE("gltf hostile: inverse bind matrices missing, of the wrong shape or not finite") {
  const tinygltf::Model m = load_model("CesiumMan.glb");
  REQUIRE(m.skins[0].inverseBindMatrices >= 0);
  {
    tinygltf::Model b = m;
    b.skins[0].inverseBindMatrices = static_cast<int>(b.accessors.size()) + 5;
    check_error(skin0(b), "inverse bind matrices unreadable");
  }
  {  // an accessor of the wrong type (a mesh's positions, VEC3)
    tinygltf::Model b = m;
    b.skins[0].inverseBindMatrices = b.meshes[0].primitives[0].attributes.at("POSITION");
    check_error(skin0(b), "inverse bind matrix values");
  }
  {  // too few matrices for the joints
    tinygltf::Model b = m;
    b.accessors[static_cast<std::size_t>(b.skins[0].inverseBindMatrices)].count -= 1;
    check_error(skin0(b), "inverse bind matrix values");
  }
  {  // the accessor's view points outside the buffer
    tinygltf::Model b = m;
    const int v = b.accessors[static_cast<std::size_t>(b.skins[0].inverseBindMatrices)].bufferView;
    b.bufferViews[static_cast<std::size_t>(v)].byteOffset = b.buffers[0].data.size() - 8;
    check_error(skin0(b), "reads past its buffer");
    b.bufferViews[static_cast<std::size_t>(v)].buffer = 9;
    check_error(skin0(b), "buffer 9 does not exist");
  }
  {  // a huge count must not overflow the bounds check
    tinygltf::Model b = m;
    b.accessors[static_cast<std::size_t>(b.skins[0].inverseBindMatrices)].count = std::size_t{1} << 62;
    check_error(skin0(b), "reads past its buffer");
  }
  {  // NaN in the matrices
    tinygltf::Model b = m;
    const tinygltf::Accessor& a = b.accessors[static_cast<std::size_t>(b.skins[0].inverseBindMatrices)];
    const tinygltf::BufferView& v = b.bufferViews[static_cast<std::size_t>(a.bufferView)];
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::memcpy(b.buffers[0].data.data() + v.byteOffset + a.byteOffset + 4 * 5, &nan, 4);
    check_error(skin0(b), "non-finite inverse bind matrix");
  }
}

TEST_CASE("gltf hostile: NaN, infinite and degenerate node transforms") {
  const tinygltf::Model m = load_model("RiggedSimple.glb");
  const std::size_t j1 = static_cast<std::size_t>(m.skins[0].joints[1]);
  auto with = [&](auto edit) {
    tinygltf::Model b = m;
    edit(b.nodes[j1]);
    return skin0(b);
  };
  check_error(with([](tinygltf::Node& n) { n.translation = {0.0, kNaN, 0.0}; }), "non-finite translation");
  check_error(with([](tinygltf::Node& n) {
                n.scale = {1.0, 1.0, std::numeric_limits<double>::infinity()};
              }),
              "non-finite translation or scale");
  check_error(with([](tinygltf::Node& n) { n.rotation = {kNaN, 0.0, 0.0, 1.0}; }), "non-finite rotation");
  check_error(with([](tinygltf::Node& n) { n.rotation = {0.0, 0.0, 0.0, 0.0}; }), "zero-length rotation");
  check_error(with([](tinygltf::Node& n) { n.scale = {0.0, 0.0, 0.0}; }), "scale");
  check_error(with([](tinygltf::Node& n) {
                n.matrix = std::vector<double>(16, 0.0);
                n.matrix[0] = n.matrix[5] = n.matrix[10] = n.matrix[15] = 1.0;
                n.matrix[12] = kNaN;
              }),
              "non-finite matrix");
  check_error(with([](tinygltf::Node& n) {
                n.matrix = std::vector<double>(16, 0.0);
                n.matrix[0] = n.matrix[5] = n.matrix[10] = n.matrix[15] = 1.0;
                n.matrix[3] = 0.5;  // projective
              }),
              "projective");
  {  // a NaN on a non-joint ancestor that is folded into the root joint
    tinygltf::Model b = m;
    const std::vector<int> parent = g::node_parents(b);
    const int root_joint = b.skins[0].joints[0];
    const int above = parent[static_cast<std::size_t>(root_joint)];
    if (above >= 0) {
      b.nodes[static_cast<std::size_t>(above)].matrix.clear();  // a matrix node would ignore its translation
      b.nodes[static_cast<std::size_t>(above)].translation = {kNaN, 0.0, 0.0};
      check_error(skin0(b), "non-finite");
    }
  }
}

TEST_CASE("gltf hostile: truncated .glb bytes are errors at every length") {
  const std::vector<unsigned char> bytes = file_bytes("RiggedSimple.glb");
  tinygltf::Model ok;
  REQUIRE(g::load_glb_bytes(bytes.data(), bytes.size(), ok).is_ok());
  int errors = 0;
  for (std::size_t n = 0; n < bytes.size(); n += (n < 256 ? 1 : 61)) {
    tinygltf::Model m;
    const upe::Status st = g::load_glb_bytes(bytes.data(), n, m, "truncated.glb");
    CHECK_FALSE(st.is_ok());
    errors += !st.is_ok();
  }
  CHECK(errors > 300);
  {  // the same through the file loader
    const std::string path = "gltf_hostile_truncated.glb";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    REQUIRE(f != nullptr);
    std::fwrite(bytes.data(), 1, bytes.size() / 2, f);
    std::fclose(f);
    upe_example::GltfCharacter ch;
    const upe::Status st = upe_example::load_gltf_character(path, ch);
    check_error(st, "the header says");
    CHECK(st.code() == upe::ErrorCode::truncated);
    std::remove(path.c_str());
  }
  {
    upe_example::GltfCharacter ch;
    CHECK(upe_example::load_gltf_character("does/not/exist.glb", ch).code() == upe::ErrorCode::io_error);
  }
}

TEST_CASE("gltf hostile: corrupt .glb headers, chunks and JSON") {
  const std::vector<unsigned char> good = file_bytes("RiggedSimple.glb");
  auto load = [](std::vector<unsigned char> b) {
    tinygltf::Model m;
    return g::load_glb_bytes(b.data(), b.size(), m, "corrupt.glb");
  };
  auto put32 = [](std::vector<unsigned char>& b, std::size_t at, uint32_t v) { std::memcpy(b.data() + at, &v, 4); };
  {
    std::vector<unsigned char> b = good;
    b[0] = 'x';
    check_error(load(b), "not a GLB");
  }
  {
    std::vector<unsigned char> b = good;
    put32(b, 4, 1);
    check_error(load(b), "version 1");
  }
  {
    std::vector<unsigned char> b = good;
    put32(b, 8, 0xFFFFFFF0u);
    check_error(load(b), "the header says");
  }
  {  // the JSON chunk claims more than the file holds
    std::vector<unsigned char> b = good;
    put32(b, 12, 0x7FFFFFF0u);
    check_error(load(b), "claims");
  }
  {
    std::vector<unsigned char> b = good;
    put32(b, 16, 0x004E4942u);  // BIN first
    check_error(load(b), "not JSON");
  }
  {  // garbage JSON
    std::vector<unsigned char> b = good;
    for (std::size_t i = 20; i < 60; ++i) b[i] = '}';
    check_error(load(b), "tinygltf could not load");
  }
  {  // accessors, buffer views and nodes that point nowhere, written through tinygltf and reloaded
    tinygltf::Model m;
    REQUIRE(g::load_glb_bytes(good.data(), good.size(), m).is_ok());
    m.skins[0].inverseBindMatrices = 77;
    std::vector<unsigned char> b = to_glb(m);
    tinygltf::Model r;
    const upe::Status st = g::load_glb_bytes(b.data(), b.size(), r, "dangling.glb");
    if (st.is_ok()) check_error(skin0(r), "inverse bind matrices unreadable");  // or tinygltf refused it
  }
  {  // random byte corruption (fixed seed): errors or a valid skeleton, never a crash
    uint64_t state = 0x9E3779B97F4A7C15ull;
    auto next = [&]() {
      state ^= state << 13;
      state ^= state >> 7;
      state ^= state << 17;
      return state;
    };
    int loaded = 0, refused = 0;
    for (int iter = 0; iter < 300; ++iter) {
      std::vector<unsigned char> b = good;
      const int flips = 1 + static_cast<int>(next() % 8);
      for (int k = 0; k < flips; ++k)
        b[static_cast<std::size_t>(next() % b.size())] = static_cast<unsigned char>(next() & 0xFF);
      upe_example::GltfCharacter ch;
      upe::Status st = g::load_glb_bytes(b.data(), b.size(), ch.model, "fuzzed.glb");
      if (st.is_ok()) st = upe_example::gltf_character_from_model(ch, "fuzzed.glb");
      if (st.is_ok()) {
        upe::JointMap map;
        (void)upe::map_joints_by_name(ch.skin.skeleton, {}, map);
        ++loaded;
      } else {
        CHECK(std::strlen(st.message()) > 0);
        ++refused;
      }
    }
    CHECK(loaded + refused == 300);
  }
}

TEST_CASE("gltf hostile: write_gltf_animation refuses a clip with NaN or of the wrong size") {
  upe_example::GltfCharacter ch;
  REQUIRE(upe_example::load_gltf_character(asset("RiggedSimple.glb"), ch).is_ok());
  const int J = ch.skin.skeleton.joint_count();
  upe::Motion clip;
  clip.joint_count = J;
  clip.frame_count = 2;
  clip.frame_time = 1.0 / 30.0;
  clip.local_rotations.assign(static_cast<std::size_t>(2 * J), glm::quat(1, 0, 0, 0));
  clip.root_translations.assign(2, glm::vec3(0.0f));
  const std::size_t animations_before = ch.model.animations.size();
  clip.local_rotations[1].x = std::numeric_limits<float>::quiet_NaN();
  check_error(upe_example::write_gltf_animation(ch, clip, "never_written.glb", "x"), "non-finite");
  clip.local_rotations[1] = glm::quat(0, 0, 0, 0);
  check_error(upe_example::write_gltf_animation(ch, clip, "never_written.glb", "x"), "zero rotation");
  clip.local_rotations[1] = glm::quat(1, 0, 0, 0);
  clip.root_translations[1].y = std::numeric_limits<float>::infinity();
  check_error(upe_example::write_gltf_animation(ch, clip, "never_written.glb", "x"), "non-finite root translation");
  clip.root_translations[1].y = 0.0f;
  clip.frame_count = 3;
  CHECK(upe_example::write_gltf_animation(ch, clip, "never_written.glb", "x").code() == upe::ErrorCode::size_mismatch);
  CHECK(ch.model.animations.size() == animations_before);  // a refused clip leaves the character as it was
  std::FILE* f = std::fopen("never_written.glb", "rb");
  CHECK(f == nullptr);
  if (f) std::fclose(f);
}

TEST_CASE("gltf writer: an animated joint with a matrix (RiggedSimple's root) is written as TRS") {
  // glTF forbids animating a matrix node (the validator's ANIMATION_CHANNEL_TARGET_NODE_MATRIX). The file is left
  // in the test's folder for scripts/test_all.sh, which runs it through the Khronos glTF-Validator.
  upe_example::GltfCharacter ch;
  REQUIRE(upe_example::load_gltf_character(asset("RiggedSimple.glb"), ch).is_ok());
  const int J = ch.skin.skeleton.joint_count();
  const std::size_t root_node = static_cast<std::size_t>(ch.skin.joint_nodes[0]);
  REQUIRE(ch.model.nodes[root_node].matrix.size() == 16);
  upe::Motion clip;
  clip.joint_count = J;
  clip.frame_count = 3;
  clip.frame_time = 1.0 / 30.0;
  for (int f = 0; f < 3; ++f) {
    for (int j = 0; j < J; ++j)
      clip.local_rotations.push_back(glm::angleAxis(0.3f * static_cast<float>(f), glm::vec3(1, 0, 0)) *
                                     ch.skin.skeleton.rest_rotations[static_cast<std::size_t>(j)]);
    clip.root_translations.push_back(ch.skin.skeleton.rest_translations[0] + glm::vec3(0.1f * static_cast<float>(f)));
  }
  const std::string path = "gltf_writer_matrix_joint.glb";
  const upe::Status st = upe_example::write_gltf_animation(ch, clip, path, "matrix_joint");
  REQUIRE_MESSAGE(st.is_ok(), st.message());
  upe_example::GltfCharacter back;
  REQUIRE(upe_example::load_gltf_character(path, back).is_ok());
  CHECK(back.model.nodes[root_node].matrix.empty());
  REQUIRE(back.model.animations.size() == 1);
  // Same rest skeleton as before the rewrite, and the last frame samples back to the clip.
  for (int j = 0; j < J; ++j) {
    const std::size_t u = static_cast<std::size_t>(j);
    CHECK(glm::length(back.skin.skeleton.rest_translations[u] - ch.skin.skeleton.rest_translations[u]) < 1e-4f);
    CHECK(std::abs(glm::dot(back.skin.skeleton.rest_rotations[u], ch.skin.skeleton.rest_rotations[u])) > 1.0f - 1e-5f);
  }
  std::vector<g::NodeLocal> locals = g::rest_locals(back.model);
  REQUIRE(g::sample_animation(back.model, 0, static_cast<float>(2.0 / 30.0), locals).is_ok());
  std::vector<glm::quat> q(static_cast<std::size_t>(J));
  std::vector<glm::vec3> t(static_cast<std::size_t>(J));
  REQUIRE(g::fk_inputs(back.model, back.skin, locals, upe::Span<glm::quat>(q.data(), q.size()),
                       upe::Span<glm::vec3>(t.data(), t.size()))
              .is_ok());
  for (int j = 0; j < J; ++j)
    CHECK(std::abs(glm::dot(q[static_cast<std::size_t>(j)],
                            clip.local_rotations[static_cast<std::size_t>(2 * J + j)])) > 1.0f - 1e-5f);
  CHECK(glm::length(t[0] - clip.root_translations[2]) < 1e-4f);
}
