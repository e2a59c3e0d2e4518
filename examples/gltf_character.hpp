// glTF characters for the examples (tinygltf; never part of include/upe):
// read a rigged character's skin as a upe::Skeleton, write the character back
// with a retargeted clip as its (only) animation.
//
// The skin -> skeleton rules are tests/gltf_skeleton.hpp's (joints in
// depth-first order, non-joint nodes between joints folded into the child's
// local transform, uniform scale baked into translations). Writing inverts the
// folding for the animation channels: a joint's upe local rotation is F.q *
// node.q and its translation F.t + F.s * F.q * node.t (F = the folded nodes'
// similarity at rest, identity when none), so node.q = F.q^-1 * q and node.t =
// F.q^-1 * (t - F.t) / F.s. Channels: a rotation per joint, the translation of
// joint 0; LINEAR samplers on one time accessor. The character's own
// animations are removed; meshes, skins, materials and textures are kept
// (image bytes stay in their buffer views, never decoded).
//
// The output passes the Khronos glTF-Validator with 0 errors (scripts/test_all.sh
// checks every humanoid in tests/data/gltf with tests/gltf_validate.js): the
// time accessor has min/max and strictly increasing times, rotations are unit
// quaternions, every value is finite (a clip with NaN/inf is an error, not a
// file), an animated joint node with a matrix is rewritten as the equivalent
// TRS (glTF forbids animating a matrix node), and the accessors and buffer
// views only the removed animations used are dropped and the buffers packed
// (the validator's UNUSED_OBJECT; the file does not grow by a clip per run).
#pragma once

#include <cmath>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "../tests/gltf_skeleton.hpp"
#include "upe/motion.hpp"
#include "upe/skeleton.hpp"
#include "upe/status.hpp"

namespace upe_example {

struct GltfCharacter {
  tinygltf::Model model;
  upe_test::gltf::SkinSkeleton skin;
  int skin_index = 0;
};

inline bool has_suffix_ci(const std::string& s, const char* suffix) {
  const std::size_t n = std::strlen(suffix);
  if (s.size() < n) return false;
  for (std::size_t i = 0; i < n; ++i) {
    char a = s[s.size() - n + i];
    if (a >= 'A' && a <= 'Z') a = static_cast<char>(a - 'A' + 'a');
    if (a != suffix[i]) return false;
  }
  return true;
}

// The skeleton of a loaded model (out.model): the skin with the most joints. `what` names it in errors.
[[nodiscard]] inline upe::Status gltf_character_from_model(GltfCharacter& out, const std::string& what) {
  if (out.model.skins.empty())
    return upe::Status::error(upe::ErrorCode::bad_skeleton, "%s has no skin (not a rigged character)", what.c_str());
  out.skin_index = 0;
  for (std::size_t i = 1; i < out.model.skins.size(); ++i)
    if (out.model.skins[i].joints.size() > out.model.skins[static_cast<std::size_t>(out.skin_index)].joints.size())
      out.skin_index = static_cast<int>(i);
  const upe::Status st = upe_test::gltf::skeleton_from_skin(out.model, out.skin_index, out.skin);
  if (!st) return upe::Status::error(st.code(), "%s: %s", what.c_str(), st.message());
  return st;
}

// Loads .glb or .gltf; the skin with the most joints becomes the skeleton.
// Hostile files are errors (tests/gltf_skeleton.hpp's checks: size limit, GLB
// header and chunks, node tree, skin joints, inverse bind matrices, finite
// transforms), never a crash.
[[nodiscard]] inline upe::Status load_gltf_character(const std::string& path, GltfCharacter& out) {
  namespace g = upe_test::gltf;
  out = GltfCharacter{};
  if (has_suffix_ci(path, ".glb")) {
    std::vector<unsigned char> bytes;
    UPE_TRY(g::read_file_bytes(path, bytes));
    UPE_TRY(g::load_glb_bytes(bytes.data(), bytes.size(), out.model, path.c_str()));
  } else {
    std::vector<unsigned char> bytes;
    UPE_TRY(g::read_file_bytes(path, bytes));  // the size limit only
    tinygltf::TinyGLTF loader;
    loader.SetImageLoader(&g::skip_image, nullptr);
    std::string err, warn;
    if (!loader.LoadASCIIFromFile(&out.model, &err, &warn, path))
      return upe::Status::error(upe::ErrorCode::io_error, "tinygltf could not load %s: %s", path.c_str(), err.c_str());
  }
  return gltf_character_from_model(out, path);
}

namespace detail {
inline int add_accessor(tinygltf::Model& m, const std::vector<float>& data, int type, std::size_t count,
                        const std::vector<double>& mn = {}, const std::vector<double>& mx = {}) {
  if (m.buffers.empty()) m.buffers.emplace_back();
  std::vector<unsigned char>& buf = m.buffers[0].data;
  while (buf.size() % 4 != 0) buf.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buf.size();
  view.byteLength = data.size() * sizeof(float);
  const std::size_t at = buf.size();
  buf.resize(at + view.byteLength);
  std::memcpy(buf.data() + at, data.data(), view.byteLength);
  m.bufferViews.push_back(view);
  tinygltf::Accessor a;
  a.bufferView = static_cast<int>(m.bufferViews.size()) - 1;
  a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  a.type = type;
  a.count = count;
  a.minValues = mn;
  a.maxValues = mx;
  m.accessors.push_back(a);
  return static_cast<int>(m.accessors.size()) - 1;
}

// Extensions known not to reference accessors or buffer views (pruning renumbers both, so a model with
// any other extension, e.g. KHR_draco_mesh_compression or EXT_mesh_gpu_instancing, is left unpruned).
inline bool extension_safe_to_prune(const std::string& e) {
  static const char* kPrefixes[] = {"KHR_materials_",        "KHR_texture_",     "KHR_lights_punctual",
                                    "KHR_mesh_quantization", "EXT_texture_webp", "EXT_texture_avif"};
  for (const char* p : kPrefixes)
    if (e.compare(0, std::strlen(p), p) == 0) return true;
  return false;
}

// Drops the accessors and buffer views nothing references (after the character's animations were removed)
// and packs every buffer to the views that remain (each view keeps its offset modulo 4, so every accessor
// keeps its alignment). Indices in meshes, skins, sparse accessors and images are renumbered.
inline void prune_unreferenced(tinygltf::Model& m) {
  for (const std::string& e : m.extensionsUsed)
    if (!extension_safe_to_prune(e)) return;
  const std::size_t A = m.accessors.size(), V = m.bufferViews.size();
  std::vector<char> acc_used(A, 0), view_used(V, 0);
  auto use_acc = [&](int a) {
    if (a >= 0 && static_cast<std::size_t>(a) < A) acc_used[static_cast<std::size_t>(a)] = 1;
  };
  auto use_view = [&](int v) {
    if (v >= 0 && static_cast<std::size_t>(v) < V) view_used[static_cast<std::size_t>(v)] = 1;
  };
  for (const tinygltf::Mesh& mesh : m.meshes)
    for (const tinygltf::Primitive& p : mesh.primitives) {
      use_acc(p.indices);
      for (const auto& kv : p.attributes) use_acc(kv.second);
      for (const auto& target : p.targets)
        for (const auto& kv : target) use_acc(kv.second);
    }
  for (const tinygltf::Skin& skin : m.skins) use_acc(skin.inverseBindMatrices);
  for (const tinygltf::Animation& an : m.animations)
    for (const tinygltf::AnimationSampler& smp : an.samplers) {
      use_acc(smp.input);
      use_acc(smp.output);
    }
  for (std::size_t a = 0; a < A; ++a) {
    if (!acc_used[a]) continue;
    const tinygltf::Accessor& acc = m.accessors[a];
    use_view(acc.bufferView);
    if (acc.sparse.isSparse) {
      use_view(acc.sparse.indices.bufferView);
      use_view(acc.sparse.values.bufferView);
    }
  }
  for (const tinygltf::Image& img : m.images) use_view(img.bufferView);
  std::vector<int> acc_new(A, -1), view_new(V, -1);
  std::vector<tinygltf::Accessor> accessors;
  std::vector<tinygltf::BufferView> views;
  for (std::size_t a = 0; a < A; ++a)
    if (acc_used[a]) {
      acc_new[a] = static_cast<int>(accessors.size());
      accessors.push_back(std::move(m.accessors[a]));
    }
  for (std::size_t v = 0; v < V; ++v)
    if (view_used[v]) {
      view_new[v] = static_cast<int>(views.size());
      views.push_back(std::move(m.bufferViews[v]));
    }
  auto acc_map = [&](int& a) {
    if (a >= 0) a = static_cast<std::size_t>(a) < A ? acc_new[static_cast<std::size_t>(a)] : -1;
  };
  auto view_map = [&](int& v) {
    if (v >= 0) v = static_cast<std::size_t>(v) < V ? view_new[static_cast<std::size_t>(v)] : -1;
  };
  for (tinygltf::Mesh& mesh : m.meshes)
    for (tinygltf::Primitive& p : mesh.primitives) {
      acc_map(p.indices);
      for (auto& kv : p.attributes) acc_map(kv.second);
      for (auto& target : p.targets)
        for (auto& kv : target) acc_map(kv.second);
    }
  for (tinygltf::Skin& skin : m.skins) acc_map(skin.inverseBindMatrices);
  for (tinygltf::Animation& an : m.animations)
    for (tinygltf::AnimationSampler& smp : an.samplers) {
      acc_map(smp.input);
      acc_map(smp.output);
    }
  for (tinygltf::Accessor& acc : accessors) {
    view_map(acc.bufferView);
    if (acc.sparse.isSparse) {
      view_map(acc.sparse.indices.bufferView);
      view_map(acc.sparse.values.bufferView);
    }
  }
  for (tinygltf::Image& img : m.images) view_map(img.bufferView);
  m.accessors = std::move(accessors);
  m.bufferViews = std::move(views);
  // Pack each buffer to its remaining views (buffers with an external uri are left as they are).
  for (std::size_t b = 0; b < m.buffers.size(); ++b) {
    tinygltf::Buffer& buf = m.buffers[b];
    if (!buf.uri.empty() && buf.uri.compare(0, 5, "data:") != 0) continue;
    std::vector<unsigned char> packed;
    bool ok = true;
    for (const tinygltf::BufferView& v : m.bufferViews)
      if (v.buffer == static_cast<int>(b) &&
          (v.byteOffset > buf.data.size() || v.byteLength > buf.data.size() - v.byteOffset))
        ok = false;
    if (!ok) continue;
    for (tinygltf::BufferView& v : m.bufferViews) {
      if (v.buffer != static_cast<int>(b)) continue;
      while (packed.size() % 4 != v.byteOffset % 4) packed.push_back(0);
      const std::size_t at = packed.size();
      packed.insert(packed.end(), buf.data.begin() + static_cast<std::ptrdiff_t>(v.byteOffset),
                    buf.data.begin() + static_cast<std::ptrdiff_t>(v.byteOffset + v.byteLength));
      v.byteOffset = at;
    }
    while (packed.size() % 4 != 0) packed.push_back(0);
    buf.data = std::move(packed);
  }
}
}  // namespace detail

// Replaces the character's animations with `clip` (upe local rotations and
// joint 0 translations of ch.skin.skeleton) and writes .glb or .gltf
// (buffers and images embedded).
[[nodiscard]] inline upe::Status write_gltf_animation(GltfCharacter& ch, const upe::Motion& clip,
                                                      const std::string& path, const std::string& name) {
  namespace g = upe_test::gltf;
  const upe::Skeleton& s = ch.skin.skeleton;
  const std::size_t J = static_cast<std::size_t>(s.joint_count());
  const std::size_t F = static_cast<std::size_t>(clip.frame_count);
  if (clip.joint_count != s.joint_count() || F == 0 || clip.local_rotations.size() != F * J ||
      clip.root_translations.size() != F)
    return upe::Status::error(upe::ErrorCode::size_mismatch,
                              "write_gltf_animation: clip of %d joints for a %zu-joint skin", clip.joint_count, J);
  for (const glm::quat& q : clip.local_rotations)
    if (!std::isfinite(q.w) || !std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z) ||
        !(glm::dot(q, q) > 1e-12f))
      return upe::Status::error(upe::ErrorCode::invalid_argument,
                                "write_gltf_animation: the clip has a non-finite or zero rotation");
  for (const glm::vec3& t : clip.root_translations)
    if (!std::isfinite(t.x) || !std::isfinite(t.y) || !std::isfinite(t.z))
      return upe::Status::error(upe::ErrorCode::invalid_argument,
                                "write_gltf_animation: the clip has a non-finite root translation");
  for (std::size_t j = 0; j < J; ++j)
    if (ch.skin.joint_nodes.size() != J || ch.skin.folded_nodes.size() != J || ch.skin.joint_nodes[j] < 0 ||
        static_cast<std::size_t>(ch.skin.joint_nodes[j]) >= ch.model.nodes.size())
      return upe::Status::error(upe::ErrorCode::size_mismatch,
                                "write_gltf_animation: the character's skin does not match its model");
  const std::vector<g::NodeLocal> rest = g::rest_locals(ch.model);
  std::vector<g::Similarity> folded(J);
  for (std::size_t j = 0; j < J; ++j)
    for (int f : ch.skin.folded_nodes[j]) {
      g::Similarity o;
      UPE_TRY(g::node_similarity(ch.model, rest[static_cast<std::size_t>(f)], f, o));
      folded[j] = g::compose(folded[j], o);
    }
  std::vector<float> times(F);
  const double dt = std::isfinite(clip.frame_time) && clip.frame_time > 0.0 ? clip.frame_time : 1.0 / 30.0;
  for (std::size_t f = 0; f < F; ++f) times[f] = static_cast<float>(static_cast<double>(f) * dt);
  for (std::size_t f = 1; f < F; ++f)  // glTF needs strictly increasing times (float precision)
    if (!(times[f] > times[f - 1]))
      return upe::Status::error(upe::ErrorCode::invalid_argument,
                                "write_gltf_animation: frame time %g s is too small for %zu frames in float", dt, F);
  // glTF forbids animating a node with a matrix: such joints get the same transform as TRS.
  std::vector<std::pair<int, g::Similarity>> matrix_joints;
  for (std::size_t j = 0; j < J; ++j) {
    const int node = ch.skin.joint_nodes[j];
    if (ch.model.nodes[static_cast<std::size_t>(node)].matrix.size() != 16) continue;
    g::Similarity sim;
    UPE_TRY(g::node_similarity(ch.model, rest[static_cast<std::size_t>(node)], node, sim));
    matrix_joints.emplace_back(node, sim);
  }
  // Nothing can fail from here on but the write: the model is changed in place.
  tinygltf::Model& m = ch.model;
  for (const auto& [node, sim] : matrix_joints) {
    tinygltf::Node& nd = m.nodes[static_cast<std::size_t>(node)];
    nd.matrix.clear();
    nd.translation = {sim.t.x, sim.t.y, sim.t.z};
    nd.rotation = {sim.q.x, sim.q.y, sim.q.z, sim.q.w};
    nd.scale = {sim.s, sim.s, sim.s};
  }
  m.animations.clear();
  detail::prune_unreferenced(m);
  tinygltf::Animation anim;
  anim.name = name;
  const int input = detail::add_accessor(m, times, TINYGLTF_TYPE_SCALAR, F, {0.0}, {double(times.back())});
  auto add_channel = [&](int node, const char* path_name, const std::vector<float>& values, int type) {
    tinygltf::AnimationSampler smp;
    smp.input = input;
    smp.output = detail::add_accessor(m, values, type, F);
    smp.interpolation = "LINEAR";
    anim.samplers.push_back(smp);
    tinygltf::AnimationChannel c;
    c.sampler = static_cast<int>(anim.samplers.size()) - 1;
    c.target_node = node;
    c.target_path = path_name;
    anim.channels.push_back(c);
  };
  for (std::size_t j = 0; j < J; ++j) {
    const int node = ch.skin.joint_nodes[j];
    const glm::quat fq_inv = glm::conjugate(folded[j].q);
    std::vector<float> q(F * 4);
    glm::quat prev(1, 0, 0, 0);
    for (std::size_t f = 0; f < F; ++f) {
      glm::quat n = glm::normalize(fq_inv * clip.local_rotations[f * J + j]);
      if (f > 0 && glm::dot(n, prev) < 0.0f) n = -n;  // shortest path for LINEAR
      prev = n;
      q[4 * f] = n.x;  // glTF order x, y, z, w
      q[4 * f + 1] = n.y;
      q[4 * f + 2] = n.z;
      q[4 * f + 3] = n.w;
    }
    add_channel(node, "rotation", q, TINYGLTF_TYPE_VEC4);
    if (j == 0) {
      std::vector<float> t(F * 3);
      for (std::size_t f = 0; f < F; ++f) {
        const glm::vec3 v = fq_inv * ((clip.root_translations[f] - folded[0].t) / folded[0].s);
        t[3 * f] = v.x;
        t[3 * f + 1] = v.y;
        t[3 * f + 2] = v.z;
      }
      add_channel(node, "translation", t, TINYGLTF_TYPE_VEC3);
    }
  }
  m.animations.push_back(anim);
  tinygltf::TinyGLTF writer;
  const bool binary = has_suffix_ci(path, ".glb");
  if (!writer.WriteGltfSceneToFile(&m, path, true, true, !binary, binary))
    return upe::Status::error(upe::ErrorCode::io_error, "tinygltf could not write %s", path.c_str());
  return upe::Status::ok();
}

}  // namespace upe_example
