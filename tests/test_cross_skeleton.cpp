// Cross-skeleton retargeting on held-out takes (training/split_manifest.json
// "test": shared/data, first 60 frames at 30 Hz) between the shipped skeletons.
//
// There is no ground truth of one take on another rig, so two errors that
// need none:
//  * bone direction error (degrees): for the limb and trunk bones both
//    skeletons have (anchor-joint pairs mapped by name: thighs, shins,
//    upper arms, forearms, pelvis -> neck, neck -> head), the angle between the
//    source's and the target's world bone directions, mean over bones and
//    frames. Proportions do not enter it.
//  * cycle error (cm): S -> T -> S on the source's own skeleton, world joints
//    vs the source, MPJPE; next to it the S -> S error (what the model loses
//    without changing skeletons).
// Bounds: measured with models/ as shipped (kPairBounds, printed by this
// test), asserted with margin.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "test_sequence_models.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/preset.hpp"
#include "upe/retarget/retarget.hpp"
#include "upe/retarget/sequence.hpp"

namespace {

struct Take {
  const char* convention;
  const char* shared;   // held-out take in shared/data
  const char* fixture;  // tests/data fallback (not held out; used only when shared/data is absent)
};

const Take kTakes[] = {
    {"cmu_mb", "cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh", "mb2010_01_01.bvh"},
    {"cmu_max", "cmu_mocap/max_friendly/131_01.bvh", "max_131_01.bvh"},
    {"daz", "cmu_mocap/daz_friendly_acrnn/indian/04.bvh", "daz_acrnn_salsa_01.bvh"},
    {"m21", "cmu_mocap/m21_reduced_60fps/female-walk.bvh", "m21_walk.bvh"},
    {"fair", "fair_animated_drawings/fair1/jumping.bvh", "fair1_dab.bvh"},
};

// Measured per pair (source -> target): bone direction error (deg) and cycle error (cm), models/ of
// 2026-12-15 (round 4: the core with L_dis, every module continued against it, r of the weak modules
// continued with the worst-joint term; models/README.md); the
// bounds are about 1.3x + 1. The daz module was trained on dance takes and cmu_max on
// 20 s of motion: daz -> cmu_max is the weakest pair.
struct PairBound {
  const char* from;
  const char* to;
  double angle_measured, cycle_measured;
};
const PairBound kPairBounds[] = {
    {"cmu_mb", "cmu_max", 6.2, 2.24}, {"cmu_mb", "daz", 11.1, 5.84},    {"cmu_mb", "m21", 4.4, 3.01},
    {"cmu_mb", "fair", 11.1, 4.30},   {"cmu_max", "cmu_mb", 4.4, 1.72}, {"cmu_max", "daz", 12.4, 9.37},
    {"cmu_max", "m21", 5.1, 2.93},    {"cmu_max", "fair", 9.3, 7.70},   {"daz", "cmu_mb", 8.4, 9.02},
    {"daz", "cmu_max", 24.9, 20.21},  {"daz", "m21", 16.1, 14.14},      {"daz", "fair", 10.0, 7.23},
    {"m21", "cmu_mb", 3.5, 2.13},     {"m21", "cmu_max", 6.7, 3.17},    {"m21", "daz", 11.6, 7.78},
    {"m21", "fair", 10.7, 6.61},      {"fair", "cmu_mb", 6.1, 2.71},    {"fair", "cmu_max", 21.6, 7.74},
    {"fair", "daz", 4.5, 3.80},       {"fair", "m21", 13.0, 5.38}};
const PairBound* pair_bound(const char* a, const char* b) {
  for (const PairBound& p : kPairBounds)
    if (std::string(p.from) == a && std::string(p.to) == b) return &p;
  return nullptr;
}

const int kBones[][2] = {{1, 4}, {4, 7}, {2, 5}, {5, 8}, {16, 18}, {18, 20}, {17, 19}, {19, 21}, {0, 12}, {12, 15}};

upe::Motion retarget_clip(const upe_test::TrainedModels& models, const upe::TopologyModel& s, const upe::Skeleton& ss,
                          const upe::TopologyModel& t, const upe::Skeleton& ts, const upe::Motion& clip) {
  upe::RetargetContext ctx;
  REQUIRE(upe::RetargetContext::create(models.core, &s, &t, 1, {}, ctx, &ss, &ts).is_ok());
  upe::LatentSequence seq;
  REQUIRE(upe::encode_sequence(ctx, clip, seq).is_ok());
  upe::Motion out;
  REQUIRE(upe::decode_sequence(ctx, seq, out).is_ok());
  return out;
}

double mpjpe_cm(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b) {
  double e = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) e += 100.0 * double(glm::length(a[i] - b[i]));
  return e / double(a.size());
}

}  // namespace

TEST_CASE("cross-skeleton: held-out takes between the shipped skeletons") {
  upe_test::TrainedModels models;
  // The shipped models/ are part of the repository: missing ones are a failure.
  REQUIRE_MESSAGE(upe_test::load_trained_models(models), "trained models not found (models/ or UPE_MODELS_DIR)");
  struct Src {
    const Take* take;
    const upe::TopologyModel* mod;
    upe::Skeleton skel;
    upe::Motion clip;
    upe::JointMap map;
  };
  std::vector<Src> srcs;
  for (const Take& t : kTakes) {
    const upe::TopologyModel* m = models.by_name(t.convention);
    if (m == nullptr) continue;
    Src s;
    s.take = &t;
    s.mod = m;
    upe::Motion full;
    if (upe_test::load_clip(t.shared, t.fixture, s.skel, full).empty()) continue;
    if (models.for_skeleton(s.skel) != m) continue;  // the take's skeleton must be the module's topology
    s.clip = upe_test::subsample(full, upe_test::step_for_30hz(full), 60);
    if (!upe::map_joints_by_name(s.skel, {}, s.map)) continue;
    srcs.push_back(std::move(s));
  }
  if (srcs.size() < 2) {
    MESSAGE("fewer than two skeletons with modules and takes: skipped");
    return;
  }
  double worst_angle = 0.0, worst_cycle_excess = 0.0;
  for (const Src& a : srcs) {
    const std::size_t Ja = static_cast<std::size_t>(a.skel.joint_count());
    const std::vector<glm::vec3> wa = upe_test::clip_world(a.skel, a.clip);
    const upe::Motion self = retarget_clip(models, *a.mod, a.skel, *a.mod, a.skel, a.clip);
    const double self_cm = mpjpe_cm(wa, upe_test::clip_world(a.skel, self));
    for (const Src& b : srcs) {
      if (&a == &b) continue;
      CAPTURE(a.take->convention);
      CAPTURE(b.take->convention);
      const upe::Motion ab = retarget_clip(models, *a.mod, a.skel, *b.mod, b.skel, a.clip);
      const std::vector<glm::vec3> wb = upe_test::clip_world(b.skel, ab);
      const std::size_t Jb = static_cast<std::size_t>(b.skel.joint_count());
      double angle = 0.0;
      int n = 0;
      for (int f = 0; f < a.clip.frame_count; ++f)
        for (const auto& bone : kBones) {
          const int a0 = a.map.joint[bone[0]], a1 = a.map.joint[bone[1]];
          const int b0 = b.map.joint[bone[0]], b1 = b.map.joint[bone[1]];
          if (a0 < 0 || a1 < 0 || b0 < 0 || b1 < 0) continue;
          const glm::vec3 da = wa[f * Ja + static_cast<std::size_t>(a1)] - wa[f * Ja + static_cast<std::size_t>(a0)];
          const glm::vec3 db = wb[f * Jb + static_cast<std::size_t>(b1)] - wb[f * Jb + static_cast<std::size_t>(b0)];
          const float c = glm::dot(glm::normalize(da), glm::normalize(db));
          angle += double(std::acos(std::max(-1.0f, std::min(1.0f, c)))) * 57.29577951308232;
          ++n;
        }
      REQUIRE(n > 0);
      angle /= n;
      // Back onto the source skeleton.
      upe::Skeleton bs = b.skel;
      upe::Motion ab_clip = ab;
      const upe::Motion aba = retarget_clip(models, *b.mod, bs, *a.mod, a.skel, ab_clip);
      const double cycle_cm = mpjpe_cm(wa, upe_test::clip_world(a.skel, aba));
      char line[300];
      std::snprintf(line, sizeof line,
                    "%-7s -> %-7s (%s, %d frames): bone direction error %.1f deg; cycle %s->%s->%s %.2f cm "
                    "(%s->%s alone %.2f cm)",
                    a.take->convention, b.take->convention, a.take->shared, a.clip.frame_count, angle,
                    a.take->convention, b.take->convention, a.take->convention, cycle_cm, a.take->convention,
                    a.take->convention, self_cm);
      MESSAGE(line);
      worst_angle = std::max(worst_angle, angle);
      worst_cycle_excess = std::max(worst_cycle_excess, cycle_cm - self_cm);
      if (const PairBound* pb = pair_bound(a.take->convention, b.take->convention)) {
        CHECK(angle <= 1.3 * pb->angle_measured + 1.0);
        CHECK(cycle_cm <= 1.3 * pb->cycle_measured + 1.0);
      } else {
        MESSAGE("  (no measured bound for this pair yet: only sanity-checked)");
        CHECK(std::isfinite(angle));
        CHECK(angle <= 60.0);
      }
    }
  }
  MESSAGE("worst bone direction error " << worst_angle << " deg, worst cycle excess " << worst_cycle_excess << " cm");
}

TEST_CASE("cross-skeleton: a source encoded through a preset (no module) vs through its module") {
  upe_test::TrainedModels models;
  // The shipped models/ are part of the repository: missing ones are a failure.
  REQUIRE_MESSAGE(upe_test::load_trained_models(models), "trained models not found (models/ or UPE_MODELS_DIR)");
  std::vector<std::unique_ptr<upe::PresetModel>> presets;
  for (const char* n : {"preset_body", "preset_thumb_index", "preset_five_fingers"})
    for (const char* suffix : {"_bf16.upew", ".upew"}) {
      const std::string path = models.dir + "/" + n + suffix;
      if (!upe_test::file_exists(path)) continue;
      auto p = std::make_unique<upe::PresetModel>();
      if (upe::PresetModel::load_file(path.c_str(), models.core, *p)) {
        presets.push_back(std::move(p));
        break;
      }
    }
  const upe::TopologyModel* target = models.by_name("m21");
  if (presets.empty() || target == nullptr) {
    MESSAGE("no presets (models/preset_*.upew) or no m21 module: preset encoding not checked");
    return;
  }
  const upe::Skeleton& ts = target->skeleton();
  const std::size_t Jt = static_cast<std::size_t>(ts.joint_count());
  upe::JointMap tmap;
  REQUIRE(upe::map_joints_by_name(ts, {}, tmap).is_ok());
  for (const Take& take : kTakes) {
    const upe::TopologyModel* sm = models.by_name(take.convention);
    if (sm == nullptr || sm == target) continue;
    upe::Skeleton ss;
    upe::Motion full;
    if (upe_test::load_clip(take.shared, take.fixture, ss, full).empty() || models.for_skeleton(ss) != sm) continue;
    const upe::Motion clip = upe_test::subsample(full, upe_test::step_for_30hz(full), 60);
    upe::JointMap smap;
    if (!upe::map_joints_by_name(ss, {}, smap)) continue;
    const std::vector<glm::vec3> ws = upe_test::clip_world(ss, clip);
    const std::size_t Js = static_cast<std::size_t>(ss.joint_count());
    // Module route.
    const upe::Motion via_module = retarget_clip(models, *sm, ss, *target, ts, clip);
    for (const auto& preset : presets) {
      CAPTURE(take.convention);
      CAPTURE(preset->name());
      upe::PresetEncodeContext pe;
      const upe::Status st = upe::PresetEncodeContext::create(models.core, *preset, ss, smap, 1, pe);
      REQUIRE_MESSAGE(st.is_ok(), st.message());
      upe::RetargetContext dec;
      REQUIRE(upe::RetargetContext::create(models.core, nullptr, target, 1, {}, dec).is_ok());
      REQUIRE(dec.set_root_scale(dec.target_root_height() / pe.source_root_height()).is_ok());
      upe::Motion via_preset = via_module;
      std::vector<float> lat(static_cast<std::size_t>(models.core.latent_size()));
      for (int f = 0; f < clip.frame_count; ++f) {
        upe::RootMotion m;
        upe::RootFrame fr;
        REQUIRE(pe.encode(clip.frame_rotations(f),
                          upe::Span<const glm::vec3>(&clip.root_translations[static_cast<std::size_t>(f)], 1), lat,
                          upe::Span<upe::RootMotion>(&m, 1), 1, upe::Span<upe::RootFrame>(&fr, 1))
                    .is_ok());
        REQUIRE(dec.decode(lat, upe::Span<const upe::RootMotion>(&m, 1),
                           upe::Span<glm::quat>(via_preset.local_rotations.data() + f * Jt, Jt),
                           upe::Span<glm::vec3>(&via_preset.root_translations[static_cast<std::size_t>(f)], 1), 1,
                           upe::Span<const upe::RootFrame>(&fr, 1))
                    .is_ok());
      }
      const std::vector<glm::vec3> wm = upe_test::clip_world(ts, via_module), wp = upe_test::clip_world(ts, via_preset);
      auto angle_vs_source = [&](const std::vector<glm::vec3>& wt) {
        double e = 0.0;
        int n = 0;
        for (int f = 0; f < clip.frame_count; ++f)
          for (const auto& bone : kBones) {
            const int a0 = smap.joint[bone[0]], a1 = smap.joint[bone[1]], b0 = tmap.joint[bone[0]],
                      b1 = tmap.joint[bone[1]];
            if (a0 < 0 || a1 < 0 || b0 < 0 || b1 < 0) continue;
            const glm::vec3 da = ws[f * Js + static_cast<std::size_t>(a1)] - ws[f * Js + static_cast<std::size_t>(a0)];
            const glm::vec3 db = wt[f * Jt + static_cast<std::size_t>(b1)] - wt[f * Jt + static_cast<std::size_t>(b0)];
            e += double(std::acos(std::max(-1.0f, std::min(1.0f, glm::dot(glm::normalize(da), glm::normalize(db)))))) *
                 57.29577951308232;
            ++n;
          }
        return n > 0 ? e / n : 0.0;
      };
      const double am = angle_vs_source(wm), ap = angle_vs_source(wp);
      double root_rel = 0.0;  // pose difference of the two routes, root-relative
      for (int f = 0; f < clip.frame_count; ++f)
        for (std::size_t j = 0; j < Jt; ++j)
          root_rel += 100.0 * double(glm::length((wp[f * Jt + j] - wp[f * Jt]) - (wm[f * Jt + j] - wm[f * Jt])));
      root_rel /= double(Jt) * clip.frame_count;
      char line[300];
      std::snprintf(line, sizeof line,
                    "%s -> m21 through preset %s (%d of %zu preset joints mapped): bone direction error %.1f deg "
                    "(module route %.1f), pose difference to the module route %.2f cm",
                    take.convention, preset->name().c_str(), preset->mapped(smap), preset->anchor_joints().size(), ap,
                    am, root_rel);
      MESSAGE(line);
      // Measured (models/ of 2026-12-12 15:10): take, preset, bone direction error (deg), pose difference (cm).
      struct PresetBound {
        const char* take;
        const char* preset;
        double angle, diff;
      };
      static const PresetBound kPresetBounds[] = {
          {"cmu_mb", "body", 4.6, 1.74},  {"cmu_mb", "thumb_index", 3.9, 1.86},  {"cmu_mb", "five_fingers", 4.2, 1.75},
          {"cmu_max", "body", 6.3, 2.17}, {"cmu_max", "thumb_index", 5.7, 2.04}, {"cmu_max", "five_fingers", 6.1, 2.25},
          {"daz", "body", 14.8, 1.04},    {"daz", "thumb_index", 15.1, 1.15},    {"daz", "five_fingers", 15.3, 1.08},
          {"fair", "body", 13.5, 1.96},   {"fair", "thumb_index", 15.0, 2.47},   {"fair", "five_fingers", 14.0, 2.28}};
      const PresetBound* pb = nullptr;
      for (const PresetBound& b : kPresetBounds)
        if (std::string(b.take) == take.convention && b.preset == preset->name()) pb = &b;
      if (pb != nullptr) {
        CHECK(ap <= 1.3 * pb->angle + 1.0);
        CHECK(root_rel <= 1.3 * pb->diff + 1.0);
      } else {
        CHECK(ap <= am + 15.0);
        CHECK(root_rel <= 15.0);
      }
    }
  }
}
