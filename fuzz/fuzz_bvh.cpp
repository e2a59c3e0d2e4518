// libFuzzer harness: the BVH reader, then FK over what it produced.
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  upe::Skeleton skel;
  upe::Motion motion;
  if (!upe::parse_bvh(text, {}, skel, motion)) return 0;
  if (!upe::validate_skeleton(skel) || motion.frame_count < 1) return 0;
  std::vector<glm::vec3> world(static_cast<std::size_t>(skel.joint_count()));
  upe::FkJob fk;
  fk.skeleton = &skel;
  fk.local_rotations = motion.frame_rotations(0);
  fk.root_translations = upe::Span<const glm::vec3>(motion.root_translations.data(), 1);
  fk.world_positions = world;
  (void)fk.run();
  return 0;
}
