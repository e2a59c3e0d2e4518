// Sequence helpers (include/upe/retarget/sequence.hpp): a clip -> latent
// sequence -> the same skeleton reproduces the clip's joints; the helpers equal
// frame-by-frame retargeting exactly; no allocation in the span forms; the
// root track follows the target's root height.
//
// Measured bounds (models/ as shipped, numbers at kSeqWalks): held-out walks
// (30 Hz, up to 150 frames) encoded and decoded onto their own skeleton,
// world joints after FK, refiner and foot contacts on.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "test_sequence_models.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/sequence.hpp"

namespace {

struct Err {
  double mean_cm = 0.0, max_cm = 0.0;
};

Err joint_error(const std::vector<glm::vec3>& a, const std::vector<glm::vec3>& b) {
  Err e;
  REQUIRE(a.size() == b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = 100.0 * double(glm::length(a[i] - b[i]));
    e.mean_cm += d;
    e.max_cm = std::max(e.max_cm, d);
  }
  e.mean_cm /= double(a.size());
  return e;
}

}  // namespace

// The walks the sequence tests use (held-out takes; shipped fallbacks), with their bounds (cm):
// world MPJPE mean and max, root-relative MPJPE mean, mapped-decode MPJPE mean.
struct SeqWalk {
  const char* shared;
  const char* fixture;
  int first;
  double mean, max, rel_mean, mapped_mean;
};
// Measured (models/ of 2026-12-12 15:10, cmu_mb the second-round module): cmu_mb walk_trial_unidentified,
// 86 frames: 1.40 cm (max 9.03; 5.98 / 33.26 with the first-round module), mapped decode 2.16 cm; m21
// female-walk, 64 frames: 1.35 cm (max 5.66), mapped 1.66 cm. Bounds about 1.3x (+0.3 for the small ones).
const SeqWalk kSeqWalks[] = {
    {"cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh", "../../examples/data/cmu_mb_walk_02_01.bvh", 1, 1.9,
     12.0, 1.9, 2.9},
    {"cmu_mocap/m21_reduced_60fps/female-walk.bvh", "m21_walk.bvh", 0, 2.0, 8.0, 2.0, 2.5},
};

TEST_CASE("sequence: encode -> decode round trip on the same skeleton, equal to per-frame retargeting") {
  upe_test::TrainedModels models;
  // The shipped models/ are part of the repository: missing ones are a failure.
  REQUIRE_MESSAGE(upe_test::load_trained_models(models), "trained models not found (models/ or UPE_MODELS_DIR)");
  for (const SeqWalk& w : kSeqWalks) {
    upe::Skeleton skel;
    upe::Motion full;
    const std::string path = upe_test::load_clip(w.shared, w.fixture, skel, full);
    REQUIRE(!path.empty());
    const upe::TopologyModel* mod = models.for_skeleton(skel);
    if (mod == nullptr) {
      MESSAGE("no module for " << path << ": skipped");
      continue;
    }
    CAPTURE(path);
    const upe::Motion clip = upe_test::subsample(full, upe_test::step_for_30hz(full), 150, w.first);
    const int F = clip.frame_count;
    const std::size_t J = static_cast<std::size_t>(skel.joint_count());
    upe::RetargetOptions opt;
    upe::RetargetContext ctx;
    REQUIRE(upe::RetargetContext::create(models.core, mod, mod, 1, opt, ctx, &skel, &skel).is_ok());
    upe::LatentSequence seq;
    upe::Status st = upe::encode_sequence(ctx, clip, seq);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    CHECK(seq.frame_count == F);
    CHECK(seq.latent_size == models.core.latent_size());
    CHECK(seq.root_height == doctest::Approx(ctx.source_root_height()));
    CHECK(seq.root_track[0].dx == 0.0f);
    upe::Motion out;
    st = upe::decode_sequence(ctx, seq, out);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    REQUIRE(out.frame_count == F);
    // Per-frame retarget gives the same numbers (same calls, same order).
    {
      upe::RetargetContext ref;
      REQUIRE(upe::RetargetContext::create(models.core, mod, mod, 1, opt, ref, &skel, &skel).is_ok());
      float worst_q = 0.0f, worst_t = 0.0f;
      std::vector<glm::quat> R(J);
      glm::vec3 root;
      for (int f = 0; f < F; ++f) {
        REQUIRE(ref.retarget(clip.frame_rotations(f),
                             upe::Span<const glm::vec3>(&clip.root_translations[static_cast<std::size_t>(f)], 1), R,
                             upe::Span<glm::vec3>(&root, 1))
                    .is_ok());
        for (std::size_t j = 0; j < J; ++j)
          worst_q = std::max(worst_q, 1.0f - std::fabs(glm::dot(R[j], out.local_rotations[f * J + j])));
        worst_t = std::max(worst_t, glm::length(root - out.root_translations[static_cast<std::size_t>(f)]));
      }
      CHECK(worst_q <= 1e-6f);
      CHECK(worst_t <= 1e-5f);
    }
    // Round trip error of the joints (world, cm).
    const std::vector<glm::vec3> src = upe_test::clip_world(skel, clip), dec = upe_test::clip_world(skel, out);
    REQUIRE(!src.empty());
    const Err e = joint_error(src, dec);
    // Relative to the root (pose only).
    std::vector<glm::vec3> src_rel(src), dec_rel(dec);
    for (int f = 0; f < F; ++f)
      for (std::size_t j = 0; j < J; ++j) {
        src_rel[f * J + j] -= src[f * J];
        dec_rel[f * J + j] -= dec[f * J];
      }
    const Err er = joint_error(src_rel, dec_rel);
    char line[256];
    std::snprintf(line, sizeof line, "%s, %d frames: world MPJPE %.2f cm (max %.2f), root-relative %.2f cm (max %.2f)",
                  path.c_str(), F, e.mean_cm, e.max_cm, er.mean_cm, er.max_cm);
    MESSAGE(line);
    // Bounds: measured on the shipped models (see the file comment), with margin.
    CHECK(e.mean_cm <= w.mean);
    CHECK(e.max_cm <= w.max);
    CHECK(er.mean_cm <= w.rel_mean);
    // The root travels like the source's (same skeleton: root_scale 1).
    for (int f = 0; f < F; ++f) CHECK(glm::length(dec[f * J] - src[f * J]) <= 1e-3f);

    // Span forms: no allocation per clip once the buffers exist.
    std::vector<float> lat(static_cast<std::size_t>(F) * static_cast<std::size_t>(seq.latent_size));
    std::vector<upe::RootMotion> track(static_cast<std::size_t>(F));
    std::vector<glm::quat> rot(static_cast<std::size_t>(F) * J);
    std::vector<glm::vec3> roots(static_cast<std::size_t>(F));
    upe::RootFrame start;
    const long before = upe_test::allocation_count();
    const upe::Status s1 = upe::encode_clip(ctx, clip.local_rotations, clip.root_translations, F, lat, track, start);
    const upe::Status s2 = upe::decode_clip(ctx, lat, track, start, F, rot, roots);
    const long after = upe_test::allocation_count();
    CHECK(s1.is_ok());
    CHECK(s2.is_ok());
    CHECK(after == before);
    CHECK(lat == seq.latents);
    // Errors name the sizes.
    const upe::Status bad = upe::decode_clip(ctx, lat, track, start, F + 1, rot, roots);
    CHECK(bad.code() == upe::ErrorCode::size_mismatch);
    CHECK(std::string(bad.message()).find("decode_clip") != std::string::npos);
  }
}

TEST_CASE("sequence: decoding onto a smaller skeleton and onto a mapped (module-less) skeleton") {
  upe_test::TrainedModels models;
  // The shipped models/ are part of the repository: missing ones are a failure.
  REQUIRE_MESSAGE(upe_test::load_trained_models(models), "trained models not found (models/ or UPE_MODELS_DIR)");
  for (const SeqWalk& w : kSeqWalks) {
    upe::Skeleton skel;
    upe::Motion full;
    const std::string path = upe_test::load_clip(w.shared, w.fixture, skel, full);
    REQUIRE(!path.empty());
    const upe::TopologyModel* mod = models.for_skeleton(skel);
    if (mod == nullptr) continue;
    CAPTURE(path);
    const upe::Motion clip = upe_test::subsample(full, upe_test::step_for_30hz(full), 60, w.first);
    const std::size_t J = static_cast<std::size_t>(skel.joint_count());
    // Encode-only context (a generator would produce this sequence).
    upe::RetargetContext enc;
    REQUIRE(upe::RetargetContext::create(models.core, mod, nullptr, 1, {}, enc, &skel).is_ok());
    upe::LatentSequence seq;
    REQUIRE(upe::encode_sequence(enc, clip, seq).is_ok());
    // Decode-only onto the same topology at half size: the root track is rescaled by root heights.
    upe::Skeleton half = skel;
    for (auto& t : half.rest_translations) t *= 0.5f;
    std::vector<float> half_offsets(mod->anchor_offsets().begin(), mod->anchor_offsets().end());
    for (float& v : half_offsets) v *= 0.5f;
    upe::RetargetContext dec;
    REQUIRE(upe::RetargetContext::create(models.core, nullptr, mod, 1, {}, dec, nullptr, &half, half_offsets).is_ok());
    upe::Motion out;
    REQUIRE(upe::decode_sequence(dec, seq, out).is_ok());
    CHECK(dec.root_scale() == doctest::Approx(0.5f).epsilon(1e-4));
    const std::vector<glm::vec3> src = upe_test::clip_world(skel, clip), small = upe_test::clip_world(half, out);
    for (int f = 0; f < clip.frame_count; ++f) CHECK(glm::length(small[f * J] - 0.5f * src[f * J]) <= 1e-3f);
    // The same sequence onto the skeleton mapped by name (no IK network: decoder + refiner).
    upe::JointMap map;
    upe::Status st = upe::map_joints_by_name(skel, {}, map);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    upe::MappedTargetContext mc;
    st = upe::MappedTargetContext::create(models.core, skel, map, 1, {}, mc);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    upe::Motion mapped;
    st = upe::decode_sequence(mc, seq, mapped);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    CHECK(mc.root_scale() == doctest::Approx(1.0f).epsilon(0.02));
    {  // Span form on the mapped context: no allocation.
      std::vector<glm::quat> rot(mapped.local_rotations.size());
      std::vector<glm::vec3> roots(mapped.root_translations.size());
      const long before = upe_test::allocation_count();
      const upe::Status s2 = upe::decode_clip(mc, seq.latents, seq.root_track, seq.start, seq.frame_count, rot, roots);
      const long after = upe_test::allocation_count();
      CHECK(s2.is_ok());
      CHECK(after == before);
      CHECK(rot == mapped.local_rotations);
    }
    const std::vector<glm::vec3> mw = upe_test::clip_world(skel, mapped);
    double err = 0.0;
    int n = 0;
    for (int f = 0; f < clip.frame_count; ++f)
      for (int a = 0; a < upe::kAnchorJointCount; ++a) {
        const int j = map.joint[a];
        if (j < 0) continue;
        err += 100.0 *
               double(glm::length(mw[f * J + static_cast<std::size_t>(j)] - src[f * J + static_cast<std::size_t>(j)]));
        ++n;
      }
    err /= n;
    MESSAGE(path << ": mapped decode (anchor + refiner, no IK network) onto its own skeleton: MPJPE over the "
                 << map.mapped_count() << " mapped joints " << err << " cm");
    CHECK(err <= w.mapped_mean);
  }
}
