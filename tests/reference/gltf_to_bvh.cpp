// Writes a glTF skin's animation as BVH (tests/data/bvh/fox_walk.bvh: Fox.glb's
// "Walk", the quadruped that upe must refuse as a BVH too):
//   g++ -std=c++17 -O1 -Iinclude -Itests tests/reference/gltf_to_bvh.cpp -ltinygltf -o /tmp/gltf_to_bvh
//   /tmp/gltf_to_bvh tests/data/gltf/Fox.glb tests/data/bvh/fox_walk.bvh 1
// Samples at 30 Hz through tests/gltf_skeleton.hpp and writes with upe::write_bvh (file units kept).
#include <cstdio>
#include <cstdlib>

#include "gltf_skeleton.hpp"
#include "upe/io/bvh_writer.hpp"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: gltf_to_bvh IN.glb OUT.bvh ANIMATION_INDEX\n");
    return 2;
  }
  namespace g = upe_test::gltf;
  tinygltf::Model model;
  g::SkinSkeleton sk;
  std::vector<float> times;
  const int anim = std::atoi(argv[3]);
  if (!g::load_glb(argv[1], model) || !g::skeleton_from_skin(model, 0, sk) || !g::keyframe_times(model, anim, times))
    return 1;
  const float end = times.empty() ? 0.0f : times.back();
  const std::size_t n = sk.joint_nodes.size();
  upe::Motion m;
  m.joint_count = static_cast<int>(n);
  m.frame_time = 1.0 / 30.0;
  std::vector<glm::quat> q(n);
  std::vector<glm::vec3> t(n);
  for (int f = 0; f / 30.0f <= end + 1e-6f; ++f) {
    std::vector<g::NodeLocal> locals = g::rest_locals(model);
    if (!g::sample_animation(model, anim, f / 30.0f, locals) || !g::fk_inputs(model, sk, locals, q, t)) return 1;
    m.local_rotations.insert(m.local_rotations.end(), q.begin(), q.end());
    m.root_translations.push_back(t[0]);
    ++m.frame_count;
  }
  upe::BvhWriteOptions o;
  o.units_per_metre = 1.0;
  if (auto st = upe::write_bvh_file(argv[2], sk.skeleton, m, o); !st) {
    std::fprintf(stderr, "%s\n", st.message());
    return 1;
  }
  std::printf("%d frames, %zu joints\n", m.frame_count, n);
  return 0;
}
