// A module for a skeleton that is the module's skeleton with joints added or
// taken away: bones split in two, twist bones, IK poles and targets, props
// (extra joints), finger chains or a spine joint removed (missing joints).
// Engine rigs are often a capture skeleton plus helpers, or minus fingers.
//
// Joints correspond by exact name. The file must hold the module's root as its
// joint 0, and every joint present in both must have, as its nearest ancestor
// among the shared joints, the same joint in both trees. The module then runs
// on a "module-shaped" skeleton: the module's tree with the file's proportions
// taken from the file's rest pose. A missing joint on the way to a present one
// (a removed spine joint) splits its chain's bone in the module's proportions; a
// missing leaf chain (fingers) takes the module's offsets, scaled to the file.
//
// Per frame (no allocation, caller's scratch):
//  * to_module_shape: file local rotations -> module-shaped ones. Shared
//    joints keep their world rotations, missing ones turn with their parent;
//    shared joints land exactly where the file puts them whenever the extra
//    joints between them hold their rest rotations (a split bone's midpoint).
//  * to_file_shape: module-shaped rotations -> the file's: shared joints keep
//    their world rotations, extra joints hold their rest local rotations.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"

namespace upe {

struct SubSkeleton {
  bool usable = false;
  std::string why;                  // when !usable
  std::vector<int> module_to_file;  // per module joint: the file joint, or -1 (missing)
  std::vector<int> file_to_module;  // per file joint: the module joint, or -1 (extra)
  Skeleton module_shaped;           // the module's tree and names, the file's proportions
  int shared = 0, missing = 0, extra = 0;
  int missing_inside = 0;  // missing joints between shared ones: the file cannot bend there, so a
                           // module-shaped pose reaches the file only approximately (refine on the file)
  [[nodiscard]] std::size_t scratch_size() const { return module_to_file.size() + file_to_module.size(); }
};

// Load time (allocates). Not usable is not an error: out.why says why.
[[nodiscard]] inline Status find_sub_skeleton(const Skeleton& module, const Skeleton& file, SubSkeleton& out,
                                              double min_shared_fraction = 0.4) {
  out = SubSkeleton{};
  UPE_TRY(validate_skeleton(module));
  UPE_TRY(validate_skeleton(file));
  const std::size_t nm = module.parents.size(), nf = file.parents.size();
  out.module_to_file.assign(nm, -1);
  out.file_to_module.assign(nf, -1);
  for (std::size_t j = 0; j < nm; ++j) {
    const int f = file.find(module.names[j]);
    out.module_to_file[j] = f;
    if (f >= 0) {
      out.file_to_module[static_cast<std::size_t>(f)] = static_cast<int>(j);
      ++out.shared;
    }
  }
  out.missing = static_cast<int>(nm) - out.shared;
  out.extra = static_cast<int>(nf) - out.shared;
  if (out.module_to_file[0] != 0) {
    out.why = "the file's root is not the module's root '" + module.names[0] + "'";
    return Status::ok();
  }
  if (out.shared < static_cast<int>(min_shared_fraction * static_cast<double>(nm) + 0.5)) {
    out.why = std::to_string(out.shared) + " of the module's " + std::to_string(nm) + " joints are in the file";
    return Status::ok();
  }
  // The nearest shared ancestor of every shared joint must agree.
  auto shared_ancestor_module = [&](std::size_t j) {
    int p = module.parents[j];
    while (p >= 0 && out.module_to_file[static_cast<std::size_t>(p)] < 0)
      p = module.parents[static_cast<std::size_t>(p)];
    return p;
  };
  auto shared_ancestor_file = [&](std::size_t i) {
    int p = file.parents[i];
    while (p >= 0 && out.file_to_module[static_cast<std::size_t>(p)] < 0) p = file.parents[static_cast<std::size_t>(p)];
    return p;
  };
  for (std::size_t j = 1; j < nm; ++j) {
    const int f = out.module_to_file[j];
    if (f < 0) continue;
    const int pm = shared_ancestor_module(j);
    const int pf = shared_ancestor_file(static_cast<std::size_t>(f));
    if (pm < 0 || pf < 0 || out.module_to_file[static_cast<std::size_t>(pm)] != pf) {
      out.why = "joint '" + module.names[j] + "' hangs from another joint in the file";
      return Status::ok();
    }
  }
  // The file's rest pose in world space (double precision).
  std::vector<glm::dquat> rg(nf);
  std::vector<glm::dvec3> rx(nf);
  for (std::size_t i = 0; i < nf; ++i) {
    const int p = file.parents[i];
    const glm::dquat r(file.rest_rotations[i]);
    const glm::dvec3 t(file.rest_translations[i]);
    if (p < 0) {
      rg[i] = r;
      rx[i] = t;
    } else {
      rg[i] = rg[static_cast<std::size_t>(p)] * r;
      rx[i] = rx[static_cast<std::size_t>(p)] + rg[static_cast<std::size_t>(p)] * t;
    }
  }
  // Body scale: shared bones' lengths, file against module.
  double len_file = 0.0, len_module = 0.0;
  for (std::size_t j = 1; j < nm; ++j) {
    const int f = out.module_to_file[j], p = module.parents[j];
    if (f < 0 || p < 0 || out.module_to_file[static_cast<std::size_t>(p)] < 0) continue;
    len_file += glm::length(rx[static_cast<std::size_t>(f)] -
                            rx[static_cast<std::size_t>(out.module_to_file[static_cast<std::size_t>(p)])]);
    len_module += double(glm::length(module.rest_translations[j]));
  }
  const double scale = len_module > 1e-9 ? len_file / len_module : 1.0;
  // Module-shaped rest: shared joints from the file (in their shared
  // ancestor's frame); a missing chain to a shared joint splits its bone.
  Skeleton& s = out.module_shaped;
  s = module;
  std::vector<char> done(nm, 0);
  done[0] = 1;
  s.rest_translations[0] = file.rest_translations[0];
  s.rest_rotations[0] = file.rest_rotations[0];
  for (std::size_t j = 1; j < nm; ++j) {
    const int f = out.module_to_file[j];
    if (f < 0) continue;
    const int a = shared_ancestor_module(j);  // >= 0, checked above
    const std::size_t fa = static_cast<std::size_t>(out.module_to_file[static_cast<std::size_t>(a)]);
    const glm::dvec3 v = glm::conjugate(rg[fa]) * (rx[static_cast<std::size_t>(f)] - rx[fa]);
    // The chain a -> ... -> j in the module: j and the missing joints above it.
    double total = 0.0;
    for (int k = static_cast<int>(j); k != a; k = module.parents[static_cast<std::size_t>(k)])
      total += double(glm::length(module.rest_translations[static_cast<std::size_t>(k)]));
    for (int k = static_cast<int>(j); k != a; k = module.parents[static_cast<std::size_t>(k)]) {
      const std::size_t kk = static_cast<std::size_t>(k);
      const double w = total > 1e-12 ? double(glm::length(module.rest_translations[kk])) / total
                                     : (k == static_cast<int>(j) ? 1.0 : 0.0);
      s.rest_translations[kk] = glm::vec3(w * v);
      s.rest_rotations[kk] = glm::quat(1, 0, 0, 0);
      done[kk] = 1;
      if (k != static_cast<int>(j)) ++out.missing_inside;
    }
  }
  for (std::size_t j = 1; j < nm; ++j)
    if (done[j] == 0) {
      s.rest_translations[j] = glm::vec3(scale * glm::dvec3(module.rest_translations[j]));
      s.rest_rotations[j] = glm::quat(1, 0, 0, 0);
    }
  UPE_TRY(validate_skeleton(s));
  out.usable = true;
  return Status::ok();
}

// One frame, file -> module-shaped local rotations. `scratch`: scratch_size().
[[nodiscard]] inline Status to_module_shape(const SubSkeleton& sub, const Skeleton& file,
                                            Span<const glm::quat> file_local, Span<glm::quat> module_local,
                                            Span<glm::quat> scratch) {
  const std::size_t nm = sub.module_to_file.size(), nf = sub.file_to_module.size();
  if (!sub.usable || file_local.size() != nf || module_local.size() != nm || scratch.size() < nm + nf ||
      file.parents.size() != nf)
    return Status::error(ErrorCode::size_mismatch, "to_module_shape: %zu / %zu rotations for %zu / %zu joints",
                         file_local.size(), module_local.size(), nf, nm);
  glm::quat* gf = scratch.data();
  glm::quat* gm = scratch.data() + nf;
  for (std::size_t i = 0; i < nf; ++i) {
    const int p = file.parents[i];
    gf[i] = p < 0 ? file_local[i] : gf[static_cast<std::size_t>(p)] * file_local[i];
  }
  const std::vector<int>& parents = sub.module_shaped.parents;
  for (std::size_t j = 0; j < nm; ++j) {
    const int f = sub.module_to_file[j], p = parents[j];
    const glm::quat gp = p < 0 ? glm::quat(1, 0, 0, 0) : gm[static_cast<std::size_t>(p)];
    gm[j] = f >= 0 ? gf[static_cast<std::size_t>(f)] : gp;
    module_local[j] = glm::normalize(glm::conjugate(gp) * gm[j]);
  }
  return Status::ok();
}

// One frame, module-shaped -> file local rotations. `scratch`: scratch_size().
[[nodiscard]] inline Status to_file_shape(const SubSkeleton& sub, const Skeleton& file,
                                          Span<const glm::quat> module_local, Span<glm::quat> file_local,
                                          Span<glm::quat> scratch) {
  const std::size_t nm = sub.module_to_file.size(), nf = sub.file_to_module.size();
  if (!sub.usable || file_local.size() != nf || module_local.size() != nm || scratch.size() < nm + nf ||
      file.parents.size() != nf)
    return Status::error(ErrorCode::size_mismatch, "to_file_shape: %zu / %zu rotations for %zu / %zu joints",
                         module_local.size(), file_local.size(), nm, nf);
  glm::quat* gm = scratch.data();
  glm::quat* gf = scratch.data() + nm;
  const std::vector<int>& parents = sub.module_shaped.parents;
  for (std::size_t j = 0; j < nm; ++j) {
    const int p = parents[j];
    gm[j] = p < 0 ? module_local[j] : gm[static_cast<std::size_t>(p)] * module_local[j];
  }
  for (std::size_t i = 0; i < nf; ++i) {
    const int p = file.parents[i], j = sub.file_to_module[i];
    const glm::quat gp = p < 0 ? glm::quat(1, 0, 0, 0) : gf[static_cast<std::size_t>(p)];
    gf[i] = j >= 0 ? gm[static_cast<std::size_t>(j)] : gp * file.rest_rotations[i];
    file_local[i] = glm::normalize(glm::conjugate(gp) * gf[i]);
  }
  return Status::ok();
}

}  // namespace upe
