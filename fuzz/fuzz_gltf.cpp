// libFuzzer harness for the glTF path of upe-retarget: bytes -> .glb checks and
// tinygltf (tests/gltf_skeleton.hpp load_glb_bytes, LoadBinaryFromMemory) ->
// skeleton_from_skin for every skin -> validate_skeleton ->
// upe::map_joints_by_name, plus the rest-pose FK inputs, one sampled frame of
// the first animation, and examples/gltf_character.hpp's pruning of unused
// accessors (after which the skin must give the same skeleton).
//
// Input: a .glb file (seeds: the small rigs of tests/data/gltf). Inputs over
// 4 MiB are skipped (the loaders' own limit, kMaxGltfBytes, is 512 MiB).
// tinygltf comes from Debian's shared library (not instrumented): ASan sees
// its heap use but libFuzzer gets no coverage from inside it.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "../examples/gltf_character.hpp"
#include "../tests/gltf_skeleton.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/skeleton.hpp"

namespace {
namespace g = upe_test::gltf;

void check(bool ok) {
  if (!ok) __builtin_trap();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > (std::size_t{4} << 20)) return 0;
  tinygltf::Model model;
  if (!g::load_glb_bytes(data, size, model, "fuzz.glb")) return 0;
  const std::size_t skins = model.skins.size() < 4 ? model.skins.size() : 4;
  for (std::size_t s = 0; s < skins; ++s) {
    g::SkinSkeleton sk;
    const upe::Status st = g::skeleton_from_skin(model, static_cast<int>(s), sk);
    if (!st) {
      check(st.message()[0] != '\0');
      continue;
    }
    check(upe::validate_skeleton(sk.skeleton).is_ok());
    check(sk.joint_nodes.size() == static_cast<std::size_t>(sk.skeleton.joint_count()));
    upe::JointMap map;
    const upe::Status ms = upe::map_joints_by_name(sk.skeleton, {}, map);
    if (ms) {
      for (int j : map.joint) check(j >= -1 && j < sk.skeleton.joint_count());
    }
    // One animated frame through the skin's folding (errors are fine, crashes are not).
    if (!model.animations.empty()) {
      std::vector<float> times;
      if (g::keyframe_times(model, 0, times) && !times.empty()) {
        std::vector<g::NodeLocal> locals = g::rest_locals(model);
        if (g::sample_animation(model, 0, times[times.size() / 2], locals)) {
          std::vector<glm::quat> q(sk.joint_nodes.size());
          std::vector<glm::vec3> t(sk.joint_nodes.size());
          (void)g::fk_inputs(model, sk, locals, upe::Span<glm::quat>(q.data(), q.size()),
                             upe::Span<glm::vec3>(t.data(), t.size()));
        }
      }
    }
    // The writer's pruning keeps everything the skin needs.
    tinygltf::Model pruned = model;
    pruned.animations.clear();
    upe_example::detail::prune_unreferenced(pruned);
    g::SkinSkeleton again;
    const upe::Status st2 = g::skeleton_from_skin(pruned, static_cast<int>(s), again);
    check(st2.is_ok() && again.skeleton.names == sk.skeleton.names && again.skeleton.parents == sk.skeleton.parents);
  }
  return 0;
}
