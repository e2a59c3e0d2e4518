// World joint positions of every frame of a clip, through FkJob (frame-major:
// frame f joint j at f * joint_count + j), for tests that compare readers.
#pragma once

#include <string>
#include <vector>

#include <doctest/doctest.h>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/motion.hpp"
#include "upe/skeleton.hpp"

namespace upe_test {

inline std::vector<glm::vec3> clip_world_positions(const upe::Skeleton& skel, const upe::Motion& motion) {
  std::vector<glm::vec3> pos(motion.local_rotations.size());
  upe::FkJob job;
  job.skeleton = &skel;
  job.batch = motion.frame_count;
  job.local_rotations = motion.local_rotations;
  job.root_translations = motion.root_translations;
  job.local_translations = motion.local_translations;
  job.world_positions = pos;
  const upe::Status s = job.run();
  INFO(std::string(s.message()));
  REQUIRE(s.is_ok());
  return pos;
}

}  // namespace upe_test
