// Test helper: a upe::Skeleton from a glTF skin, animation sampling, and an
// independent reference (4x4 matrices chained over the glTF node tree).
//
// tinygltf comes from Debian's libtinygltf-dev/libtinygltf2d: the header
// declares, the shared library (linked by tests/CMakeLists.txt) implements,
// so no TU here defines TINYGLTF_IMPLEMENTATION or STB_IMAGE_IMPLEMENTATION
// (doing so would also need nlohmann/json.hpp and stb_image.h, which are not
// installed). Tests only; upe itself never sees glTF.
//
// How a skin becomes a upe skeleton:
//  * Joints are the skin's joints, in depth-first order of the node tree
//    (children in file order), so every parent comes before its children.
//    The upe parent of a joint is its nearest ancestor that is a skin joint
//    (-1 when there is none; a skin may have several roots).
//  * Non-joint nodes between a joint and its upe parent (for a root: all its
//    ancestors, e.g. an armature node or CesiumMan's Z-up -> Y-up matrix) are
//    folded into that joint's local transform, on the rest pose and on every
//    animated frame alike.
//  * upe's FK is rigid (no scale). Scale is handled honestly: a node scale (or
//    a folded ancestor's scale) that is uniform to within kUniformScaleTol is
//    baked into the translations below it (child local translation x the
//    parent's cumulative scale), which reproduces glTF's world positions
//    exactly. A non-uniform scale beyond that tolerance, a shear or a mirror is
//    reported as an error (the test skips that character or frame with a
//    message). Tiny authoring noise such as 0.99998 is averaged.
//
// Hostile input (tests/test_gltf_hostile.cpp, fuzz/fuzz_gltf.cpp) is an error,
// never a crash or a hang: files over kMaxGltfBytes, a GLB whose header does
// not match its size, node indices out of range, a node with two parents or a
// cycle in the node tree, a skin with no joints, a joint listed twice, more
// joints than upe::Skeleton::kMaxJoints, an inverse-bind-matrix accessor that
// is missing, the wrong type or size or not finite (a skin without one is
// legal glTF: identity matrices), non-finite or zero-length transforms.
#pragma once

#if defined(__GNUC__) || defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wsign-conversion"
#endif
#include <tiny_gltf.h>
#if defined(__GNUC__) || defined(__clang__)
#pragma GCC diagnostic pop
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat3x3.hpp>
#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe_test::gltf {

// A scale whose largest and smallest components differ by more than this
// (relative) is treated as non-uniform.
inline constexpr float kUniformScaleTol = 1e-3f;

// Larger glTF files are refused before tinygltf parses them.
inline constexpr std::size_t kMaxGltfBytes = std::size_t{512} << 20;

// One node's local transform: TRS, or a matrix (glTF forbids animating those).
struct NodeLocal {
  glm::vec3 t{0.0f};
  glm::quat q{1.0f, 0.0f, 0.0f, 0.0f};
  glm::vec3 s{1.0f};
  bool has_matrix = false;
  glm::mat4 matrix{1.0f};

  [[nodiscard]] glm::mat4 to_matrix() const {
    if (has_matrix) return matrix;
    return glm::translate(glm::mat4(1.0f), t) * glm::mat4_cast(glm::normalize(q)) * glm::scale(glm::mat4(1.0f), s);
  }
};

// Images are not needed: skip decoding them (the embedded textures are MBs).
inline bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                       void*) {
  return true;
}

// A .glb in memory: the 12-byte header and the chunk headers are checked
// against `size` before tinygltf sees the bytes.
[[nodiscard]] inline upe::Status load_glb_bytes(const unsigned char* bytes, std::size_t size, tinygltf::Model& model,
                                                const char* what = "GLB") {
  if (size > kMaxGltfBytes)
    return upe::Status::error(upe::ErrorCode::invalid_argument, "%s: %zu bytes, more than the %zu-byte limit", what,
                              size, kMaxGltfBytes);
  auto u32 = [&](std::size_t at) {
    uint32_t v;
    std::memcpy(&v, bytes + at, 4);
    return v;
  };
  if (size < 20 || std::memcmp(bytes, "glTF", 4) != 0)
    return upe::Status::error(upe::ErrorCode::parse_error, "%s: not a GLB file (no 'glTF' header)", what);
  if (u32(4) != 2)
    return upe::Status::error(upe::ErrorCode::parse_error, "%s: GLB version %u (only 2 is supported)", what, u32(4));
  if (u32(8) != size)
    return upe::Status::error(upe::ErrorCode::truncated, "%s: the header says %u bytes, the file has %zu", what, u32(8),
                              size);
  // Chunks: (length, type, data padded to 4); the first is the JSON.
  for (std::size_t at = 12; at < size;) {
    if (size - at < 8) return upe::Status::error(upe::ErrorCode::truncated, "%s: truncated chunk header", what);
    const std::size_t len = u32(at);
    if (len > size - at - 8)
      return upe::Status::error(upe::ErrorCode::truncated, "%s: chunk at byte %zu claims %zu bytes, %zu are left", what,
                                at, len, size - at - 8);
    if (at == 12 && u32(at + 4) != 0x4E4F534Au)
      return upe::Status::error(upe::ErrorCode::parse_error, "%s: the first chunk is not JSON", what);
    at += 8 + len;
  }
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&skip_image, nullptr);
  std::string err, warn;
  if (!loader.LoadBinaryFromMemory(&model, &err, &warn, bytes, static_cast<unsigned int>(size)))
    return upe::Status::error(upe::ErrorCode::parse_error, "tinygltf could not load %s: %s", what, err.c_str());
  return upe::Status::ok();
}

// Reads a whole file (at most kMaxGltfBytes).
[[nodiscard]] inline upe::Status read_file_bytes(const std::string& path, std::vector<unsigned char>& out) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return upe::Status::error(upe::ErrorCode::io_error, "cannot open %s", path.c_str());
  out.clear();
  unsigned char chunk[1 << 16];
  std::size_t n;
  while ((n = std::fread(chunk, 1, sizeof(chunk), f)) > 0) {
    if (out.size() + n > kMaxGltfBytes) {
      std::fclose(f);
      return upe::Status::error(upe::ErrorCode::invalid_argument, "%s is larger than the %zu-byte limit", path.c_str(),
                                kMaxGltfBytes);
    }
    out.insert(out.end(), chunk, chunk + n);
  }
  const bool bad = std::ferror(f) != 0;
  std::fclose(f);
  if (bad) return upe::Status::error(upe::ErrorCode::io_error, "cannot read %s", path.c_str());
  return upe::Status::ok();
}

[[nodiscard]] inline upe::Status load_glb(const std::string& path, tinygltf::Model& model) {
  std::vector<unsigned char> bytes;
  UPE_TRY(read_file_bytes(path, bytes));
  return load_glb_bytes(bytes.data(), bytes.size(), model, path.c_str());
}

// ---------------------------------------------------------------- accessors

[[nodiscard]] inline int component_count(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return 1;
    case TINYGLTF_TYPE_VEC2:
      return 2;
    case TINYGLTF_TYPE_VEC3:
      return 3;
    case TINYGLTF_TYPE_VEC4:
      return 4;
    case TINYGLTF_TYPE_MAT4:
      return 16;
    default:
      return 0;
  }
}

// Reads an accessor as floats (count * components), de-normalising integer
// components as the glTF spec says (animation outputs may be normalised ints).
[[nodiscard]] inline upe::Status read_floats(const tinygltf::Model& model, int accessor_index, std::vector<float>& out,
                                             int& components) {
  if (accessor_index < 0 || accessor_index >= static_cast<int>(model.accessors.size()))
    return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d does not exist", accessor_index);
  const tinygltf::Accessor& a = model.accessors[static_cast<std::size_t>(accessor_index)];
  if (a.sparse.isSparse)
    return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d is sparse (not supported by this helper)",
                              accessor_index);
  components = component_count(a.type);
  if (components == 0 || a.bufferView < 0)
    return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d: unsupported type or no buffer view",
                              accessor_index);
  if (a.bufferView >= static_cast<int>(model.bufferViews.size()))
    return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d: buffer view %d does not exist", accessor_index,
                              a.bufferView);
  const tinygltf::BufferView& view = model.bufferViews[static_cast<std::size_t>(a.bufferView)];
  if (view.buffer < 0 || view.buffer >= static_cast<int>(model.buffers.size()))
    return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d: buffer %d does not exist", accessor_index,
                              view.buffer);
  const tinygltf::Buffer& buffer = model.buffers[static_cast<std::size_t>(view.buffer)];
  const int stride = a.ByteStride(view);
  if (stride <= 0) return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d: bad stride", accessor_index);
  const int comp_size = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
  if (comp_size <= 0)
    return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d: component type %d not supported",
                              accessor_index, a.componentType);
  // Every size is checked against the buffer before it is multiplied (no overflow on hostile counts).
  const std::size_t size = buffer.data.size();
  if (view.byteOffset > size || view.byteLength > size - view.byteOffset || a.byteOffset > view.byteLength ||
      a.count > size)
    return upe::Status::error(upe::ErrorCode::truncated, "accessor %d reads past its buffer", accessor_index);
  const std::size_t begin = view.byteOffset + a.byteOffset;
  const std::size_t need = a.count == 0 ? 0
                                        : begin + (a.count - 1) * static_cast<std::size_t>(stride) +
                                              static_cast<std::size_t>(components * comp_size);
  if (need > size || need > view.byteOffset + view.byteLength)
    return upe::Status::error(upe::ErrorCode::truncated, "accessor %d reads past its buffer", accessor_index);
  out.resize(a.count * static_cast<std::size_t>(components));
  for (std::size_t i = 0; i < a.count; ++i) {
    const unsigned char* elem = buffer.data.data() + begin + i * static_cast<std::size_t>(stride);
    for (int c = 0; c < components; ++c) {
      const unsigned char* p = elem + c * comp_size;
      float v = 0.0f;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
          std::memcpy(&v, p, sizeof(float));
          break;
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
          int8_t x;
          std::memcpy(&x, p, 1);
          v = a.normalized ? std::max(static_cast<float>(x) / 127.0f, -1.0f) : static_cast<float>(x);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
          uint8_t x;
          std::memcpy(&x, p, 1);
          v = a.normalized ? static_cast<float>(x) / 255.0f : static_cast<float>(x);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          int16_t x;
          std::memcpy(&x, p, 2);
          v = a.normalized ? std::max(static_cast<float>(x) / 32767.0f, -1.0f) : static_cast<float>(x);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t x;
          std::memcpy(&x, p, 2);
          v = a.normalized ? static_cast<float>(x) / 65535.0f : static_cast<float>(x);
          break;
        }
        default:
          return upe::Status::error(upe::ErrorCode::bad_tensor, "accessor %d: component type %d not supported",
                                    accessor_index, a.componentType);
      }
      out[i * static_cast<std::size_t>(components) + static_cast<std::size_t>(c)] = v;
    }
  }
  return upe::Status::ok();
}

// ---------------------------------------------------------------- node tree

[[nodiscard]] inline std::vector<NodeLocal> rest_locals(const tinygltf::Model& model) {
  std::vector<NodeLocal> out(model.nodes.size());
  for (std::size_t i = 0; i < model.nodes.size(); ++i) {
    const tinygltf::Node& n = model.nodes[i];
    NodeLocal& l = out[i];
    if (n.matrix.size() == 16) {
      l.has_matrix = true;
      for (int k = 0; k < 16; ++k) glm::value_ptr(l.matrix)[k] = static_cast<float>(n.matrix[static_cast<size_t>(k)]);
    }
    if (n.translation.size() == 3)
      l.t = glm::vec3(static_cast<float>(n.translation[0]), static_cast<float>(n.translation[1]),
                      static_cast<float>(n.translation[2]));
    if (n.rotation.size() == 4)  // glTF order x, y, z, w
      l.q = glm::quat(static_cast<float>(n.rotation[3]), static_cast<float>(n.rotation[0]),
                      static_cast<float>(n.rotation[1]), static_cast<float>(n.rotation[2]));
    if (n.scale.size() == 3)
      l.s = glm::vec3(static_cast<float>(n.scale[0]), static_cast<float>(n.scale[1]), static_cast<float>(n.scale[2]));
  }
  return out;
}

// parent[node], -1 for a node that is nobody's child (children out of range
// are skipped; check_node_tree reports them).
[[nodiscard]] inline std::vector<int> node_parents(const tinygltf::Model& model) {
  std::vector<int> parent(model.nodes.size(), -1);
  for (std::size_t i = 0; i < model.nodes.size(); ++i)
    for (int c : model.nodes[i].children)
      if (c >= 0 && static_cast<std::size_t>(c) < parent.size())
        parent[static_cast<std::size_t>(c)] = static_cast<int>(i);
  return parent;
}

// The node hierarchy must be a forest (glTF 2.0 section 3.5.3): children in
// range, no node its own child, no node with two parents, no cycle.
[[nodiscard]] inline upe::Status check_node_tree(const tinygltf::Model& model) {
  const std::size_t n = model.nodes.size();
  std::vector<int> parent(n, -1);
  for (std::size_t i = 0; i < n; ++i)
    for (int c : model.nodes[i].children) {
      if (c < 0 || static_cast<std::size_t>(c) >= n)
        return upe::Status::error(upe::ErrorCode::bad_skeleton, "node %zu has child %d, which does not exist", i, c);
      if (static_cast<std::size_t>(c) == i)
        return upe::Status::error(upe::ErrorCode::bad_skeleton, "node %zu is its own child", i);
      if (parent[static_cast<std::size_t>(c)] >= 0)
        return upe::Status::error(upe::ErrorCode::bad_skeleton,
                                  "node %d has two parents (%d and %zu): the node hierarchy is not a tree", c,
                                  parent[static_cast<std::size_t>(c)], i);
      parent[static_cast<std::size_t>(c)] = static_cast<int>(i);
    }
  // With one parent per node, a node that does not reach a root in n steps is on a cycle.
  std::vector<char> reaches_root(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t steps = 0;
    int a = static_cast<int>(i);
    while (a >= 0 && !reaches_root[static_cast<std::size_t>(a)] && steps <= n) {
      a = parent[static_cast<std::size_t>(a)];
      ++steps;
    }
    if (steps > n)
      return upe::Status::error(upe::ErrorCode::bad_skeleton, "node %zu is on a cycle of the node hierarchy", i);
    for (int b = static_cast<int>(i); b >= 0 && !reaches_root[static_cast<std::size_t>(b)];
         b = parent[static_cast<std::size_t>(b)])
      reaches_root[static_cast<std::size_t>(b)] = 1;
  }
  return upe::Status::ok();
}

// The reference: world matrix of every node, a plain glm::mat4 chain over the
// tree (translation * rotation * scale, or the node matrix), scale included.
// Computed in double precision to keep it independent of upe's float FK.
[[nodiscard]] inline std::vector<glm::dmat4> world_matrices(const tinygltf::Model& model,
                                                            const std::vector<NodeLocal>& locals) {
  const std::vector<int> parent = node_parents(model);
  std::vector<glm::dmat4> world(model.nodes.size(), glm::dmat4(1.0));
  std::vector<char> done(model.nodes.size(), 0);
  // Parents are resolved first by walking up; node trees are shallow.
  for (std::size_t i = 0; i < model.nodes.size(); ++i) {
    std::vector<int> chain;
    for (int n = static_cast<int>(i); n >= 0 && !done[static_cast<std::size_t>(n)] && chain.size() <= parent.size();
         n = parent[static_cast<std::size_t>(n)])
      chain.push_back(n);  // bounded: a cycle (see check_node_tree) cannot hang
    for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
      const std::size_t n = static_cast<std::size_t>(*it);
      const glm::dmat4 local(locals[n].to_matrix());
      world[n] = parent[n] < 0 ? local : world[static_cast<std::size_t>(parent[n])] * local;
      done[n] = 1;
    }
  }
  return world;
}

// ---------------------------------------------------------------- skeleton

struct SkinSkeleton {
  upe::Skeleton skeleton;
  std::vector<int> joint_nodes;  // upe joint -> glTF node
  // Non-joint nodes between each joint and its upe parent, outermost first.
  std::vector<std::vector<int>> folded_nodes;
  int folded_root_ancestors = 0;  // how many non-joint ancestors the roots carry in total
};

// A rigid transform with a uniform scale: x -> t + s * (q * x).
struct Similarity {
  glm::vec3 t{0.0f};
  glm::quat q{1.0f, 0.0f, 0.0f, 0.0f};
  float s = 1.0f;
};

// Splits a 4x4 affine matrix into a similarity; error on shear, mirror or
// non-uniform scale.
[[nodiscard]] inline upe::Status decompose_similarity(const glm::mat4& m, Similarity& out, const char* what) {
  const glm::vec3 c0(m[0]), c1(m[1]), c2(m[2]);
  const float l0 = glm::length(c0), l1 = glm::length(c1), l2 = glm::length(c2);
  const float lmax = std::max(l0, std::max(l1, l2)), lmin = std::min(l0, std::min(l1, l2));
  if (!(lmin > 1e-12f) || (lmax - lmin) > kUniformScaleTol * lmax)
    return upe::Status::error(upe::ErrorCode::invalid_argument,
                              "%s has a non-uniform scale (%g, %g, %g): upe's FK has no scale", what,
                              static_cast<double>(l0), static_cast<double>(l1), static_cast<double>(l2));
  const glm::mat3 r(c0 / l0, c1 / l1, c2 / l2);
  const float shear = std::max(std::abs(glm::dot(r[0], r[1])),
                               std::max(std::abs(glm::dot(r[0], r[2])), std::abs(glm::dot(r[1], r[2]))));
  if (shear > kUniformScaleTol)
    return upe::Status::error(upe::ErrorCode::invalid_argument, "%s has a shear (%g)", what,
                              static_cast<double>(shear));
  if (glm::determinant(r) < 0.0f)
    return upe::Status::error(upe::ErrorCode::invalid_argument, "%s mirrors (negative determinant)", what);
  out.t = glm::vec3(m[3]);
  out.q = glm::normalize(glm::quat_cast(r));
  out.s = (l0 + l1 + l2) / 3.0f;
  return upe::Status::ok();
}

[[nodiscard]] inline upe::Status node_similarity(const tinygltf::Model& model, const NodeLocal& l, int node,
                                                 Similarity& out) {
  char what[160];
  std::snprintf(what, sizeof(what), "node %d ('%.100s')", node,
                model.nodes[static_cast<std::size_t>(node)].name.c_str());
  if (l.has_matrix) {
    for (int k = 0; k < 16; ++k)
      if (!std::isfinite(glm::value_ptr(l.matrix)[k]))
        return upe::Status::error(upe::ErrorCode::non_finite, "%s has a non-finite matrix", what);
    if (std::abs(l.matrix[0][3]) > 1e-6f || std::abs(l.matrix[1][3]) > 1e-6f || std::abs(l.matrix[2][3]) > 1e-6f ||
        std::abs(l.matrix[3][3] - 1.0f) > 1e-6f)
      return upe::Status::error(upe::ErrorCode::invalid_argument, "%s has a projective matrix (last row not 0 0 0 1)",
                                what);
    return decompose_similarity(l.matrix, out, what);
  }
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(l.t[k]) || !std::isfinite(l.s[k]))
      return upe::Status::error(upe::ErrorCode::non_finite, "%s has a non-finite translation or scale", what);
  if (!std::isfinite(l.q.w) || !std::isfinite(l.q.x) || !std::isfinite(l.q.y) || !std::isfinite(l.q.z))
    return upe::Status::error(upe::ErrorCode::non_finite, "%s has a non-finite rotation", what);
  if (!(glm::dot(l.q, l.q) > 1e-12f))
    return upe::Status::error(upe::ErrorCode::invalid_argument, "%s has a zero-length rotation quaternion", what);
  const float smax = std::max(std::abs(l.s.x), std::max(std::abs(l.s.y), std::abs(l.s.z)));
  const float smin = std::min(l.s.x, std::min(l.s.y, l.s.z));
  if (!(smin > 0.0f) || (smax - smin) > kUniformScaleTol * smax)
    return upe::Status::error(upe::ErrorCode::invalid_argument,
                              "%s has a non-uniform or negative scale (%g, %g, %g): upe's FK has no scale", what,
                              static_cast<double>(l.s.x), static_cast<double>(l.s.y), static_cast<double>(l.s.z));
  out.t = l.t;
  out.q = glm::normalize(l.q);
  out.s = (l.s.x + l.s.y + l.s.z) / 3.0f;
  return upe::Status::ok();
}

// a then b (b is the child): x -> a(b(x)).
[[nodiscard]] inline Similarity compose(const Similarity& a, const Similarity& b) {
  Similarity r;
  r.t = a.t + a.s * (a.q * b.t);
  r.q = a.q * b.q;
  r.s = a.s * b.s;
  return r;
}

// FK inputs for one pose: per upe joint the local rotation and local
// translation, with folded non-joint nodes and baked uniform scale (see the
// file comment). `locals` is one NodeLocal per glTF node (rest or sampled).
[[nodiscard]] inline upe::Status fk_inputs(const tinygltf::Model& model, const SkinSkeleton& sk,
                                           const std::vector<NodeLocal>& locals, upe::Span<glm::quat> out_q,
                                           upe::Span<glm::vec3> out_t) {
  const std::size_t n = sk.joint_nodes.size();
  if (out_q.size() != n || out_t.size() != n)
    return upe::Status::error(upe::ErrorCode::size_mismatch, "fk_inputs: buffers hold %zu/%zu, skeleton has %zu",
                              out_q.size(), out_t.size(), n);
  std::vector<float> cumulative_scale(n, 1.0f);
  for (std::size_t j = 0; j < n; ++j) {
    Similarity rel;  // relative to the upe parent's frame, scale included
    for (int f : sk.folded_nodes[j]) {
      Similarity o;
      UPE_TRY(node_similarity(model, locals[static_cast<std::size_t>(f)], f, o));
      rel = compose(rel, o);
    }
    Similarity own;
    UPE_TRY(node_similarity(model, locals[static_cast<std::size_t>(sk.joint_nodes[j])], sk.joint_nodes[j], own));
    rel = compose(rel, own);
    const int p = sk.skeleton.parents[j];
    const float parent_scale = p < 0 ? 1.0f : cumulative_scale[static_cast<std::size_t>(p)];
    // The upe parent's world frame is rigid; its scale multiplies everything below it.
    out_t[j] = parent_scale * rel.t;
    out_q[j] = rel.q;
    cumulative_scale[j] = parent_scale * rel.s;
  }
  return upe::Status::ok();
}

// Builds the skeleton of skin `skin_index`, rest pose = the nodes' own TRS.
[[nodiscard]] inline upe::Status skeleton_from_skin(const tinygltf::Model& model, int skin_index, SkinSkeleton& out) {
  if (skin_index < 0 || skin_index >= static_cast<int>(model.skins.size()))
    return upe::Status::error(upe::ErrorCode::invalid_argument, "skin %d does not exist", skin_index);
  const tinygltf::Skin& skin = model.skins[static_cast<std::size_t>(skin_index)];
  out = SkinSkeleton{};
  if (skin.joints.empty()) return upe::Status::error(upe::ErrorCode::bad_skeleton, "skin %d has no joints", skin_index);
  if (skin.joints.size() > static_cast<std::size_t>(upe::Skeleton::kMaxJoints))
    return upe::Status::error(upe::ErrorCode::too_many_joints, "skin %d has %zu joints, the maximum is %d", skin_index,
                              skin.joints.size(), upe::Skeleton::kMaxJoints);
  UPE_TRY(check_node_tree(model));
  std::vector<char> is_joint(model.nodes.size(), 0);
  for (int j : skin.joints) {
    if (j < 0 || static_cast<std::size_t>(j) >= model.nodes.size())
      return upe::Status::error(upe::ErrorCode::bad_skeleton, "skin %d lists joint node %d, which does not exist",
                                skin_index, j);
    if (is_joint[static_cast<std::size_t>(j)])
      return upe::Status::error(upe::ErrorCode::bad_skeleton, "skin %d lists node %d twice", skin_index, j);
    is_joint[static_cast<std::size_t>(j)] = 1;
  }
  if (skin.inverseBindMatrices >= 0) {  // optional in glTF (identity when absent); checked when present
    std::vector<float> ibm;
    int comps = 0;
    const upe::Status st = read_floats(model, skin.inverseBindMatrices, ibm, comps);
    if (!st)
      return upe::Status::error(upe::ErrorCode::bad_tensor, "skin %d: inverse bind matrices unreadable: %s", skin_index,
                                st.message());
    if (comps != 16 || ibm.size() != skin.joints.size() * 16u)
      return upe::Status::error(upe::ErrorCode::size_mismatch,
                                "skin %d: %zu inverse bind matrix values for %zu joints (want MAT4 per joint)",
                                skin_index, ibm.size(), skin.joints.size());
    for (float v : ibm)
      if (!std::isfinite(v))
        return upe::Status::error(upe::ErrorCode::non_finite, "skin %d has a non-finite inverse bind matrix",
                                  skin_index);
  }
  const std::vector<int> parent = node_parents(model);

  std::vector<int> upe_index(model.nodes.size(), -1);
  // Depth-first over every tree of the file (scene roots first in file order).
  std::vector<int> stack;
  for (std::size_t r = model.nodes.size(); r-- > 0;)
    if (parent[r] < 0) stack.push_back(static_cast<int>(r));
  while (!stack.empty()) {
    const int node = stack.back();
    stack.pop_back();
    const tinygltf::Node& nd = model.nodes[static_cast<std::size_t>(node)];
    if (is_joint[static_cast<std::size_t>(node)]) {
      std::vector<int> folded;
      int a = parent[static_cast<std::size_t>(node)];
      while (a >= 0 && !is_joint[static_cast<std::size_t>(a)]) {
        folded.push_back(a);
        a = parent[static_cast<std::size_t>(a)];
      }
      std::reverse(folded.begin(), folded.end());
      const int upe_parent = a < 0 ? -1 : upe_index[static_cast<std::size_t>(a)];
      if (upe_parent < 0) out.folded_root_ancestors += static_cast<int>(folded.size());
      std::string name = nd.name.empty() ? "node_" + std::to_string(node) : nd.name;
      if (out.skeleton.find(name) >= 0) name += "#" + std::to_string(node);
      upe_index[static_cast<std::size_t>(node)] = out.skeleton.add_joint(std::move(name), upe_parent, glm::vec3(0.0f));
      out.joint_nodes.push_back(node);
      out.folded_nodes.push_back(std::move(folded));
    }
    for (auto it = nd.children.rbegin(); it != nd.children.rend(); ++it) stack.push_back(*it);
  }
  if (out.joint_nodes.size() != skin.joints.size())
    return upe::Status::error(upe::ErrorCode::bad_skeleton, "skin %d: %zu joints listed, %zu reached in the node tree",
                              skin_index, skin.joints.size(), out.joint_nodes.size());
  UPE_TRY(fk_inputs(model, out, rest_locals(model), out.skeleton.rest_rotations, out.skeleton.rest_translations));
  return upe::validate_skeleton(out.skeleton);
}

// ---------------------------------------------------------------- animation

// Every keyframe time of every channel of the animation, sorted, unique.
[[nodiscard]] inline upe::Status keyframe_times(const tinygltf::Model& model, int anim_index,
                                                std::vector<float>& times) {
  if (anim_index < 0 || anim_index >= static_cast<int>(model.animations.size()))
    return upe::Status::error(upe::ErrorCode::invalid_argument, "animation %d does not exist", anim_index);
  const tinygltf::Animation& anim = model.animations[static_cast<std::size_t>(anim_index)];
  times.clear();
  for (const tinygltf::AnimationChannel& ch : anim.channels) {
    if (ch.sampler < 0 || ch.sampler >= static_cast<int>(anim.samplers.size()))
      return upe::Status::error(upe::ErrorCode::bad_tensor, "animation %d: sampler %d does not exist", anim_index,
                                ch.sampler);
    std::vector<float> in;
    int comps = 0;
    UPE_TRY(read_floats(model, anim.samplers[static_cast<std::size_t>(ch.sampler)].input, in, comps));
    times.insert(times.end(), in.begin(), in.end());
  }
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end()), times.end());
  return upe::Status::ok();
}

// Spherical linear interpolation along the shorter arc (glTF LINEAR rotations).
[[nodiscard]] inline glm::quat slerp_shortest(glm::quat a, glm::quat b, float u) {
  float d = glm::dot(a, b);
  if (d < 0.0f) {
    b = -b;
    d = -d;
  }
  if (d > 0.9995f) return glm::normalize(a * (1.0f - u) + b * u);
  const float theta = std::acos(std::min(d, 1.0f));
  const float st = std::sin(theta);
  return glm::normalize(a * (std::sin((1.0f - u) * theta) / st) + b * (std::sin(u * theta) / st));
}

// Overwrites the animated TRS of `locals` with the animation's value at `time`.
// LINEAR (slerp for rotations), STEP and CUBICSPLINE (Hermite, glTF layout
// in-tangent, value, out-tangent) are supported; before the first / after the
// last key a channel holds its end value. "weights" channels are ignored.
[[nodiscard]] inline upe::Status sample_animation(const tinygltf::Model& model, int anim_index, float time,
                                                  std::vector<NodeLocal>& locals) {
  if (anim_index < 0 || anim_index >= static_cast<int>(model.animations.size()))
    return upe::Status::error(upe::ErrorCode::invalid_argument, "animation %d does not exist", anim_index);
  if (!std::isfinite(time))
    return upe::Status::error(upe::ErrorCode::non_finite, "sample_animation: time is not finite");
  const tinygltf::Animation& anim = model.animations[static_cast<std::size_t>(anim_index)];
  for (const tinygltf::AnimationChannel& ch : anim.channels) {
    if (ch.sampler < 0 || ch.sampler >= static_cast<int>(anim.samplers.size()))
      return upe::Status::error(upe::ErrorCode::bad_tensor, "animation %d: sampler %d does not exist", anim_index,
                                ch.sampler);
    int width = 0;
    if (ch.target_path == "translation" || ch.target_path == "scale")
      width = 3;
    else if (ch.target_path == "rotation")
      width = 4;
    else
      continue;
    if (ch.target_node < 0 || ch.target_node >= static_cast<int>(locals.size())) continue;
    const tinygltf::AnimationSampler& smp = anim.samplers[static_cast<std::size_t>(ch.sampler)];
    std::vector<float> in, outv;
    int in_comps = 0, out_comps = 0;
    UPE_TRY(read_floats(model, smp.input, in, in_comps));
    UPE_TRY(read_floats(model, smp.output, outv, out_comps));
    const bool cubic = smp.interpolation == "CUBICSPLINE";
    const bool step = smp.interpolation == "STEP";
    const std::size_t keys = in.size();
    const std::size_t per_key = cubic ? 3u : 1u;
    if (keys == 0 || out_comps != width || outv.size() != keys * per_key * static_cast<std::size_t>(width))
      return upe::Status::error(upe::ErrorCode::bad_tensor,
                                "animation %d channel on node %d: %zu keys but %zu output values of width %d",
                                anim_index, ch.target_node, keys, outv.size(), out_comps);
    for (std::size_t i = 0; i < keys; ++i)  // glTF: finite, strictly increasing (the search below relies on it)
      if (!std::isfinite(in[i]) || (i > 0 && !(in[i] > in[i - 1])))
        return upe::Status::error(upe::ErrorCode::bad_tensor,
                                  "animation %d channel on node %d: key times not finite and strictly increasing",
                                  anim_index, ch.target_node);
    // value(k): the keyframe value; tangent(k, 0|2): in/out tangent (cubic only).
    auto elem = [&](std::size_t k, std::size_t slot) {
      const std::size_t base = (k * per_key + (cubic ? slot : 0u)) * static_cast<std::size_t>(width);
      return glm::vec4(outv[base], outv[base + 1], outv[base + 2], width == 4 ? outv[base + 3] : 0.0f);
    };
    glm::vec4 v;
    std::size_t k = 0;
    float u = 0.0f;
    if (time <= in.front()) {
      k = 0;
    } else if (time >= in.back()) {
      k = keys - 1;
    } else {
      k = static_cast<std::size_t>(std::upper_bound(in.begin(), in.end(), time) - in.begin()) - 1;
      u = (time - in[k]) / (in[k + 1] - in[k]);
    }
    if (u == 0.0f || step) {
      v = elem(k, 1);
    } else if (cubic) {
      const float td = in[k + 1] - in[k];
      const float u2 = u * u, u3 = u2 * u;
      v = (2 * u3 - 3 * u2 + 1) * elem(k, 1) + (u3 - 2 * u2 + u) * td * elem(k, 2) +
          (-2 * u3 + 3 * u2) * elem(k + 1, 1) + (u3 - u2) * td * elem(k + 1, 0);
    } else if (width == 4) {
      const glm::vec4 a = elem(k, 1), b = elem(k + 1, 1);
      const glm::quat q = slerp_shortest(glm::quat(a.w, a.x, a.y, a.z), glm::quat(b.w, b.x, b.y, b.z), u);
      v = glm::vec4(q.x, q.y, q.z, q.w);
    } else {
      v = (1.0f - u) * elem(k, 1) + u * elem(k + 1, 1);
    }
    NodeLocal& l = locals[static_cast<std::size_t>(ch.target_node)];
    if (l.has_matrix)
      return upe::Status::error(upe::ErrorCode::bad_skeleton, "animation %d targets node %d, which has a matrix",
                                anim_index, ch.target_node);
    if (ch.target_path == "translation")
      l.t = glm::vec3(v);
    else if (ch.target_path == "scale")
      l.s = glm::vec3(v);
    else
      l.q = glm::normalize(glm::quat(v.w, v.x, v.y, v.z));
  }
  return upe::Status::ok();
}

// The skin's bind pose per skin joint (W_j = M IBM_j^-1, M = the world matrix of
// joint 0's non-joint ancestors; MODULE_CONTRACT.md 3.1): what a glTF character
// module is matched against and converted with.
[[nodiscard]] inline upe::Status skin_bind_pose(const tinygltf::Model& model, int skin_index, const SkinSkeleton& sk,
                                                std::vector<glm::vec3>& pos, std::vector<glm::quat>& rot) {
  const tinygltf::Skin& skin = model.skins[static_cast<std::size_t>(skin_index)];
  std::vector<float> ibm;
  int comps = 16;
  if (skin.inverseBindMatrices >= 0) UPE_TRY(read_floats(model, skin.inverseBindMatrices, ibm, comps));
  if (comps != 16 || (!ibm.empty() && ibm.size() != 16 * skin.joints.size()))
    return upe::Status::error(upe::ErrorCode::bad_tensor, "inverse bind matrices: %zu floats for %zu joints",
                              ibm.size(), skin.joints.size());
  const std::vector<glm::dmat4> world = world_matrices(model, rest_locals(model));
  const std::vector<int> parent = node_parents(model);
  const int a = parent[static_cast<std::size_t>(sk.joint_nodes[0])];
  const glm::dmat4 M = a >= 0 ? world[static_cast<std::size_t>(a)] : glm::dmat4(1.0);
  const std::size_t J = sk.joint_nodes.size();
  pos.resize(J);
  rot.resize(J);
  for (std::size_t j = 0; j < J; ++j) {
    std::size_t k = 0;
    while (k < skin.joints.size() && skin.joints[k] != sk.joint_nodes[j]) ++k;
    glm::dmat4 inv(1.0);
    if (!ibm.empty())
      for (int c = 0; c < 16; ++c)
        glm::value_ptr(inv)[c] = static_cast<double>(ibm[16 * k + static_cast<std::size_t>(c)]);
    const glm::dmat4 W = M * glm::inverse(inv);
    pos[j] = glm::vec3(W[3]);
    const glm::dmat3 R(glm::normalize(glm::dvec3(W[0])), glm::normalize(glm::dvec3(W[1])),
                       glm::normalize(glm::dvec3(W[2])));
    rot[j] = glm::normalize(glm::quat(glm::mat3(R)));
  }
  return upe::Status::ok();
}

}  // namespace upe_test::gltf
