// BVH writer: a skeleton and a sampled clip in upe's conventions (metres, Y up,
// facing +Z) to a BVH file that upe::read_bvh_file reads back to the same
// world positions.
//
//  * Units: centimetres by default (BvhWriteOptions::units_per_metre = 100),
//    which the reader's unit inference recognises for human heights
//    (1.25-2.25 m); pass BvhOptions::scale = 0.01 to read back anything else.
//  * Joints named "<parent>_end" that are leaves become End Site blocks;
//    other leaves get a zero-length End Site (read back as "<name>_end").
//  * Channels: the root "Xposition Yposition Zposition Zrotation Yrotation
//    Xrotation", every other joint "Zrotation Yrotation Xrotation", i.e.
//    R = Rz * Ry * Rx (degrees). BVH has no rest rotations: the full local
//    rotations of the clip are written, so animated frames are exact even for
//    a skeleton whose rest rotations are not identity (its BVH rest pose is
//    then not the skeleton's).
//  * One root (joint 0); local translation channels are not written.
// Tools only (allocates, uses stdio); not for the per-frame path.
#pragma once

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/motion.hpp"
#include "upe/rotation.hpp"
#include "upe/skeleton.hpp"
#include "upe/status.hpp"

namespace upe {

struct BvhWriteOptions {
  double units_per_metre = 100.0;
  int precision = 6;  // significant digits
};

// R = Rz(z) Ry(y) Rx(x): returns degrees (z, y, x).
[[nodiscard]] inline glm::dvec3 euler_zyx_degrees(const glm::quat& q) {
  const glm::dmat3 m(quat_to_matrix(glm::normalize(q)));  // m[col][row]
  const double r20 = m[0][2];
  double z, y, x;
  if (std::fabs(r20) < 0.999999) {
    y = std::asin(-r20);
    z = std::atan2(m[0][1], m[0][0]);
    x = std::atan2(m[1][2], m[2][2]);
  } else {  // gimbal lock: put everything in x
    y = r20 < 0 ? 1.5707963267948966 : -1.5707963267948966;
    z = 0.0;
    x = std::atan2(-m[2][1], m[1][1]);
  }
  const double deg = 57.29577951308232;
  return {z * deg, y * deg, x * deg};
}

namespace detail {
[[nodiscard]] inline bool is_end_name(const std::string& n) {
  return n.size() > 4 && n.compare(n.size() - 4, 4, "_end") == 0;
}
}  // namespace detail

[[nodiscard]] inline Status write_bvh(std::FILE* out, const Skeleton& s, const Motion& m,
                                      const BvhWriteOptions& options = {}) {
  UPE_TRY(validate_skeleton(s));
  UPE_TRY(validate_motion(s, m));
  const int n = s.joint_count();
  for (int j = 1; j < n; ++j)
    if (s.parents[static_cast<std::size_t>(j)] < 0)
      return Status::error(ErrorCode::bad_skeleton, "write_bvh: joint %d ('%s') is a second root; BVH needs one", j,
                           s.names[static_cast<std::size_t>(j)].c_str());
  std::vector<std::vector<int>> children(static_cast<std::size_t>(n));
  for (int j = 1; j < n; ++j) children[static_cast<std::size_t>(s.parents[static_cast<std::size_t>(j)])].push_back(j);
  std::vector<unsigned char> end_site(static_cast<std::size_t>(n), 0);
  for (int j = 1; j < n; ++j)
    end_site[static_cast<std::size_t>(j)] =
        children[static_cast<std::size_t>(j)].empty() && detail::is_end_name(s.names[static_cast<std::size_t>(j)]);
  const double k = options.units_per_metre;
  const int p = options.precision;
  std::vector<int> order;  // joints with channels, in file order
  // Iterative depth-first write (children in index order == depth-first order).
  struct Item {
    int joint;
    int depth;
    bool close;
  };
  std::vector<Item> stack = {{0, 0, false}};
  std::fprintf(out, "HIERARCHY\n");
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    const std::string ind(static_cast<std::size_t>(it.depth) * 2, ' ');
    if (it.close) {
      std::fprintf(out, "%s}\n", ind.c_str());
      continue;
    }
    const std::size_t j = static_cast<std::size_t>(it.joint);
    const glm::dvec3 o = glm::dvec3(s.rest_translations[j]) * k;
    if (end_site[j]) {
      std::fprintf(out, "%sEnd Site\n%s{\n%s  OFFSET %.*g %.*g %.*g\n%s}\n", ind.c_str(), ind.c_str(), ind.c_str(), p,
                   o.x, p, o.y, p, o.z, ind.c_str());
      continue;
    }
    order.push_back(it.joint);
    std::fprintf(out, "%s%s %s\n%s{\n", ind.c_str(), j == 0 ? "ROOT" : "JOINT", s.names[j].c_str(), ind.c_str());
    std::fprintf(out, "%s  OFFSET %.*g %.*g %.*g\n", ind.c_str(), p, o.x, p, o.y, p, o.z);
    if (j == 0)
      std::fprintf(out, "%s  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n", ind.c_str());
    else
      std::fprintf(out, "%s  CHANNELS 3 Zrotation Yrotation Xrotation\n", ind.c_str());
    stack.push_back({it.joint, it.depth, true});
    const std::vector<int>& ch = children[j];
    if (ch.empty()) {
      const std::string in2(static_cast<std::size_t>(it.depth + 1) * 2, ' ');
      std::fprintf(out, "%sEnd Site\n%s{\n%s  OFFSET 0 0 0\n%s}\n", in2.c_str(), in2.c_str(), in2.c_str(), in2.c_str());
    }
    for (auto c = ch.rbegin(); c != ch.rend(); ++c) stack.push_back({*c, it.depth + 1, false});
  }
  const double ft = m.frame_time > 0.0 ? m.frame_time : 1.0 / 30.0;
  std::fprintf(out, "MOTION\nFrames: %d\nFrame Time: %.9g\n", m.frame_count, ft);
  for (int f = 0; f < m.frame_count; ++f) {
    const glm::dvec3 r = glm::dvec3(m.root_translations[static_cast<std::size_t>(f)]) * k;
    std::fprintf(out, "%.*g %.*g %.*g", p, r.x, p, r.y, p, r.z);
    for (const int j : order) {
      const glm::dvec3 e = euler_zyx_degrees(
          m.local_rotations[static_cast<std::size_t>(f) * static_cast<std::size_t>(n) + static_cast<std::size_t>(j)]);
      std::fprintf(out, " %.*g %.*g %.*g", p, e.x, p, e.y, p, e.z);
    }
    std::fprintf(out, "\n");
  }
  if (std::ferror(out)) return Status::error(ErrorCode::io_error, "write_bvh: write error");
  return Status::ok();
}

[[nodiscard]] inline Status write_bvh_file(const std::string& path, const Skeleton& s, const Motion& m,
                                           const BvhWriteOptions& options = {}) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr)
    return Status::error(ErrorCode::io_error, "cannot create '%s': %s", path.c_str(), std::strerror(errno));
  const Status st = write_bvh(f, s, m, options);
  if (std::fclose(f) != 0 && st.is_ok()) return Status::error(ErrorCode::io_error, "error closing '%s'", path.c_str());
  return st;
}

}  // namespace upe
