// Shared by test_sequence.cpp, test_contact.cpp and test_cross_skeleton.cpp:
// the trained models (core + every topology module) from $UPE_MODELS_DIR
// (colon-separated directories) or the repository's models/, and clips from
// shared/data (held-out takes) with the tests/data fixtures as fallback.
#pragma once

#include <dirent.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/model.hpp"

namespace upe_test {

struct TrainedModels {
  std::string dir;
  upe::CoreModel core;
  std::vector<std::unique_ptr<upe::TopologyModel>> modules;
  [[nodiscard]] bool ok() const { return !modules.empty(); }
  [[nodiscard]] const upe::TopologyModel* by_name(const std::string& n) const {
    for (const auto& m : modules)
      if (m->name() == n) return m.get();
    return nullptr;
  }
  // glTF bind-pose modules (MODULE_CONTRACT.md 3.1) are never picked, as in upe-retarget.
  [[nodiscard]] const upe::TopologyModel* for_skeleton(const upe::Skeleton& s) const {
    for (const auto& m : modules)
      if (!m->gltf_bind_form() && m->skeleton().names == s.names && m->skeleton().parents == s.parents) return m.get();
    return nullptr;
  }
};

inline bool file_exists(const std::string& p) {
  struct stat st;
  return stat(p.c_str(), &st) == 0;
}

// The first directory that has a core file and at least one module of it.
// Cores: core.upew, else core_bf16.upew (the f32 and bf16 cores share one core_id).
inline bool load_trained_models(TrainedModels& out) {
  const char* env = std::getenv("UPE_MODELS_DIR");
  std::string list = env != nullptr ? env : std::string(UPE_TEST_DATA_DIR) + "/../../models";
  std::size_t pos = 0;
  while (pos <= list.size()) {
    const std::size_t c = list.find(':', pos);
    const std::string d = list.substr(pos, c == std::string::npos ? std::string::npos : c - pos);
    pos = c == std::string::npos ? list.size() + 1 : c + 1;
    if (d.empty()) continue;
    std::string core_path = d + "/core.upew";
    if (!file_exists(core_path)) core_path = d + "/core_bf16.upew";
    if (!file_exists(core_path)) continue;
    out.dir = d;
    if (!upe::CoreModel::load_file(core_path.c_str(), out.core)) continue;
    DIR* dir = opendir(d.c_str());
    if (dir == nullptr) continue;
    std::vector<std::string> files;
    while (dirent* e = readdir(dir)) {
      const std::string n = e->d_name;
      if (n.size() > 5 && n.compare(n.size() - 5, 5, ".upew") == 0 && n.find("_golden") == std::string::npos &&
          n.compare(0, 4, "core") != 0 && n.compare(0, 7, "preset_") != 0)
        files.push_back(d + "/" + n);
    }
    closedir(dir);
    std::sort(files.begin(), files.end());
    for (const std::string& f : files) {
      auto m = std::make_unique<upe::TopologyModel>();
      if (!upe::TopologyModel::load_file(f.c_str(), out.core, *m)) continue;
      if (out.by_name(m->name()) != nullptr) continue;  // f32 and bf16 copies: the first (sorted) wins
      out.modules.push_back(std::move(m));
    }
    if (out.ok()) return true;
  }
  return false;
}

// A clip: shared/data/<rel> when present (the full held-out take), else the
// tests/data fixture. Returns the path read ("" when neither loads).
inline std::string load_clip(const std::string& shared_rel, const std::string& fixture, upe::Skeleton& s,
                             upe::Motion& m) {
  const std::string shared = std::string(UPE_SHARED_DATA_DIR) + "/" + shared_rel;
  if (!shared_rel.empty() && file_exists(shared) && upe::read_bvh_file(shared, {}, s, m)) return shared;
  const std::string fix = std::string(UPE_TEST_DATA_DIR) + "/bvh/" + fixture;
  if (!fixture.empty() && upe::read_bvh_file(fix, {}, s, m)) return fix;
  return "";
}

// Every frame's world joints (frames * joints).
inline std::vector<glm::vec3> clip_world(const upe::Skeleton& s, const upe::Motion& m, int frames = -1) {
  const int F = frames < 0 ? m.frame_count : std::min(frames, m.frame_count);
  const std::size_t J = static_cast<std::size_t>(s.joint_count());
  std::vector<glm::vec3> w(J * static_cast<std::size_t>(F));
  upe::Span<const glm::vec3> lt;
  if (!m.local_translations.empty()) lt = upe::Span<const glm::vec3>(m.local_translations.data(), J * F);
  upe::FkJob fk{&s,
                F,
                upe::Span<const glm::quat>(m.local_rotations.data(), J * static_cast<std::size_t>(F)),
                upe::Span<const glm::vec3>(m.root_translations.data(), static_cast<std::size_t>(F)),
                lt,
                w,
                {}};
  if (!fk.run()) w.clear();
  return w;
}

// Takes every `step`-th frame of a clip (to bring 60/120 Hz takes near 30 Hz and keep tests short).
inline upe::Motion subsample(const upe::Motion& m, int step, int max_frames, int first = 0) {
  upe::Motion o;
  o.joint_count = m.joint_count;
  o.frame_time = m.frame_time * step;
  const std::size_t J = static_cast<std::size_t>(m.joint_count);
  for (int f = first; f < m.frame_count && o.frame_count < max_frames; f += step) {
    o.local_rotations.insert(o.local_rotations.end(), m.local_rotations.begin() + static_cast<std::ptrdiff_t>(f * J),
                             m.local_rotations.begin() + static_cast<std::ptrdiff_t>((f + 1) * J));
    o.root_translations.push_back(m.root_translations[static_cast<std::size_t>(f)]);
    if (!m.local_translations.empty())
      o.local_translations.insert(o.local_translations.end(),
                                  m.local_translations.begin() + static_cast<std::ptrdiff_t>(f * J),
                                  m.local_translations.begin() + static_cast<std::ptrdiff_t>((f + 1) * J));
    ++o.frame_count;
  }
  return o;
}

inline int step_for_30hz(const upe::Motion& m) {
  const double hz = m.frame_time > 0.0 ? 1.0 / m.frame_time : 30.0;
  const int s = static_cast<int>(std::lround(hz / 30.0));
  return s < 1 ? 1 : s;
}

}  // namespace upe_test
