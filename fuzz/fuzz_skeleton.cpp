// libFuzzer harness: random skeletons (0 to 1024 joints, several roots, parent
// cycles and out-of-range parents, duplicate and empty names, zero / NaN / Inf
// offsets, non-unit rest rotations) through validate_skeleton,
// map_joints_by_name, IkRefiner::create (+ one refiner run) and one frame of FK
// (with and without world rotations kept, which must agree bit for bit).
//
// Input: 2 bytes joint count (little-endian, mod 1025), 1 byte of flags, then
// 4 bytes per joint: parent mode, name, offset, rotation (missing bytes: a
// chain "j<index>" with 10 cm bones, identity rotations).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/ik/ik_refiner.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/skeleton.hpp"

namespace {

struct Reader {
  const std::uint8_t* data;
  std::size_t size, at = 0;
  std::uint8_t next(std::uint8_t fallback) { return at < size ? data[at++] : fallback; }
};

const char* const kNames[] = {
    "Hips",          "Spine",          "Spine1",         "Spine2",         "Neck",          "Head",      "LeftUpLeg",
    "LeftLeg",       "LeftFoot",       "LeftToeBase",    "RightUpLeg",     "RightLeg",      "RightFoot", "RightToeBase",
    "LeftShoulder",  "LeftArm",        "LeftForeArm",    "LeftHand",       "RightShoulder", "RightArm",  "RightForeArm",
    "RightHand",     "LeftHandThumb1", "LeftHandIndex1", "mixamorig:Hips", "pelvis",        "root",      "lfemur",
    "Bip01 L Thigh", "upperarm_l",     "Neck1",          "Chest"};
constexpr int kNameCount = static_cast<int>(sizeof(kNames) / sizeof(kNames[0]));

int parent_of(int j, std::uint8_t mode, int n) {
  if (j == 0) return (mode & 0x0f) == 0x0f ? 0 : -1;  // rarely: joint 0 not a root
  switch (mode & 7) {
    case 0:
      return -1;  // another root
    case 6:
      return (mode >> 3) % (n + 1);  // anywhere: cycles, self, later joints
    case 7:
      return (mode & 8) ? -2 - (mode >> 4) : n + (mode >> 4);  // out of range
    default:
      return j - 1 - (mode >> 3) % j;  // an earlier joint (the usual case)
  }
}

std::string name_of(int j, std::uint8_t b) {
  if (b == 0xff) return std::string();
  if (b < 2 * kNameCount) return kNames[b % kNameCount];  // duplicates when used twice
  return "j" + std::to_string(j);
}

glm::vec3 offset_of(std::uint8_t b) {
  switch (b & 15) {
    case 0:
      return glm::vec3(0.0f);
    case 1:
      return glm::vec3(std::numeric_limits<float>::quiet_NaN(), 0.1f, 0.0f);
    case 2:
      return glm::vec3(0.0f, std::numeric_limits<float>::infinity(), 0.0f);
    case 3:
      return glm::vec3(1e30f, -1e30f, 1e30f);
    default:
      return glm::vec3(0.01f * static_cast<float>(b >> 4) - 0.05f, 0.1f, 0.002f * static_cast<float>(b & 15));
  }
}

glm::quat rotation_of(std::uint8_t b) {
  switch (b & 15) {
    case 1:
      return glm::quat(0, 0, 0, 0);
    case 2:
      return glm::quat(std::numeric_limits<float>::quiet_NaN(), 0, 0, 0);
    case 3:
      return glm::quat(2, 0, 0, 0);  // not unit
    default:
      return upe::quat_from_axis_angle(glm::normalize(glm::vec3(1.0f, static_cast<float>(b & 3), 0.5f)),
                                       0.05f * static_cast<float>(b >> 2));
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Reader r{data, size};
  const int n = (r.next(0) | (r.next(0) << 8)) % (upe::Skeleton::kMaxJoints + 1);
  const std::uint8_t flags = r.next(0);
  upe::Skeleton s;
  for (int j = 0; j < n; ++j) {
    const int parent = parent_of(j, r.next(j == 0 ? 0 : 1), n);
    std::string name = name_of(j, r.next(0xfe));
    s.add_joint(std::move(name), parent, offset_of(r.next(0x58)), rotation_of(r.next(0)));
  }
  if ((flags & 1) != 0 && !s.names.empty()) s.names.pop_back();  // arrays that disagree
  if ((flags & 2) != 0 && !s.rest_rotations.empty()) s.rest_rotations.pop_back();

  const upe::Status valid = upe::validate_skeleton(s);

  upe::JointMap map;
  const upe::Status mapped = upe::map_joints_by_name(s, {}, map);
  if (!valid && mapped) __builtin_trap();
  if (!valid && mapped.code() != valid.code())
    __builtin_trap();  // validation's own error, prefixed  // mapping must refuse what validation refuses
  if (mapped)
    for (int j : map.joint)
      if (j >= s.joint_count()) __builtin_trap();

  upe::IkSettings settings;
  settings.max_iterations = 2;
  settings.solve_root_translation = (flags & 4) != 0;
  upe::IkRefiner refiner;
  const upe::Status created = upe::IkRefiner::create(s, settings, {}, {}, refiner);
  if (static_cast<bool>(valid) != static_cast<bool>(created)) __builtin_trap();

  if (!valid) return 0;  // FkJob's contract: a validated skeleton
  const std::size_t count = static_cast<std::size_t>(s.joint_count());
  std::vector<glm::quat> local(s.rest_rotations);
  for (std::size_t j = 0; j < count; ++j) local[j] = rotation_of(r.next(static_cast<std::uint8_t>(j * 37u))) * local[j];
  std::vector<glm::vec3> pos(count), pos_kept(count);
  std::vector<glm::quat> world_kept(count);
  upe::FkJob fk{&s, 1, local, {}, {}, pos, {}};
  upe::FkJob kept{&s, 1, local, {}, {}, pos_kept, world_kept};
  const upe::Status a = fk.run(), b = kept.run();
  if (a.code() != b.code()) __builtin_trap();
  if (a && std::memcmp(pos.data(), pos_kept.data(), sizeof(glm::vec3) * count) != 0) __builtin_trap();

  if (created && a) {
    upe::IkContext ctx;
    if (!upe::IkContext::create(refiner, ctx)) __builtin_trap();
    std::vector<glm::quat> solution(s.rest_rotations);
    glm::vec3 root = s.rest_translations[0];
    // Targets: the FK of the random pose (finite when FK succeeded).
    upe::IkResult result;
    if (!refiner.run(ctx, pos, solution, root, &result)) __builtin_trap();
    if (result.iterations > settings.max_iterations) __builtin_trap();
  }
  return 0;
}
