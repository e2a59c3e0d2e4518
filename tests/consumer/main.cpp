// Uses upe's public headers the way an engine would; returns 0 on success.
#include <cstdio>
#include <vector>

#include "upe/fk.hpp"
#include "upe/mlp/mlp.hpp"

int main() {
  upe::Skeleton s;
  s.add_joint("root", -1, {0, 1, 0});
  s.add_joint("child", 0, {0, 0.5f, 0});
  if (!upe::validate_skeleton(s)) return 1;
  std::vector<glm::quat> local(2, glm::quat(1, 0, 0, 0));
  std::vector<glm::vec3> world(2);
  upe::FkJob job;
  job.skeleton = &s;
  job.local_rotations = local;
  job.world_positions = world;
  const upe::Status st = job.run();
  if (!st) {
    std::printf("fk failed: %s\n", st.message());
    return 1;
  }
  std::printf("consumer ok: child at y=%.2f, MLP backend %s\n", static_cast<double>(world[1].y),
              upe::Mlp::backend_name());
  return world[1].y > 1.49f && world[1].y < 1.51f ? 0 : 1;
}
