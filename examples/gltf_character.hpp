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
#pragma once

#include <cstring>
#include <string>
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

// Loads .glb or .gltf; the skin with the most joints becomes the skeleton.
[[nodiscard]] inline upe::Status load_gltf_character(const std::string& path, GltfCharacter& out) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&upe_test::gltf::skip_image, nullptr);
  std::string err, warn;
  const bool ok = has_suffix_ci(path, ".glb") ? loader.LoadBinaryFromFile(&out.model, &err, &warn, path)
                                              : loader.LoadASCIIFromFile(&out.model, &err, &warn, path);
  if (!ok)
    return upe::Status::error(upe::ErrorCode::io_error, "tinygltf could not load %s: %s", path.c_str(), err.c_str());
  if (out.model.skins.empty())
    return upe::Status::error(upe::ErrorCode::bad_skeleton, "%s has no skin (not a rigged character)", path.c_str());
  out.skin_index = 0;
  for (std::size_t i = 1; i < out.model.skins.size(); ++i)
    if (out.model.skins[i].joints.size() > out.model.skins[static_cast<std::size_t>(out.skin_index)].joints.size())
      out.skin_index = static_cast<int>(i);
  return upe_test::gltf::skeleton_from_skin(out.model, out.skin_index, out.skin);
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
  const std::vector<g::NodeLocal> rest = g::rest_locals(ch.model);
  std::vector<g::Similarity> folded(J);
  for (std::size_t j = 0; j < J; ++j)
    for (int f : ch.skin.folded_nodes[j]) {
      g::Similarity o;
      UPE_TRY(g::node_similarity(ch.model, rest[static_cast<std::size_t>(f)], f, o));
      folded[j] = g::compose(folded[j], o);
    }
  tinygltf::Model& m = ch.model;
  m.animations.clear();
  tinygltf::Animation anim;
  anim.name = name;
  std::vector<float> times(F);
  const double dt = clip.frame_time > 0.0 ? clip.frame_time : 1.0 / 30.0;
  for (std::size_t f = 0; f < F; ++f) times[f] = static_cast<float>(static_cast<double>(f) * dt);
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
