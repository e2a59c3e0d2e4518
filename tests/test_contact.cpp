// Root motion and foot contact: a walk retargeted onto a much shorter and a much
// taller version of its own skeleton (every rest offset scaled, the decoder
// given the scaled proportions). Root motion is scaled by the ratio of root
// heights (leg lengths); the feet must neither float nor sink and must not
// slide while the source foot is planted.
//
// Contacts (per foot joint: ankle and toe base of each side, from joint_map):
// source joint height above that joint's lowest height in the clip < 4 cm and
// horizontal speed < 0.35 m/s (source units; the thresholds are scaled with
// the target for nothing: contacts are decided on the source only).
// Per contact frame, height error = |y_target - s * y_source| (s = the scale;
// both floors are at s * the source floor since the root height is scaled);
// per contact (a run of consecutive contact frames) slide = the target joint's
// horizontal path length over the run, reported next to s * the source's own.
//
// Measured with models/ as shipped (numbers below, at the bounds), bounds with margin. Foot contacts
// (RetargetOptions::foot_contacts) and leg IK are on.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "test_sequence_models.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/mapped_target.hpp"
#include "upe/retarget/retarget.hpp"

namespace {

struct ContactStats {
  int contacts = 0, contact_frames = 0;
  double height_err_mean_cm = 0.0, height_err_max_cm = 0.0;
  double slide_mean_cm = 0.0, slide_max_cm = 0.0, source_slide_mean_cm = 0.0;
};

// world: frames * J joints of source and target; s: target / source scale.
ContactStats contact_stats(const std::vector<glm::vec3>& src, const std::vector<glm::vec3>& tgt, std::size_t J,
                           int frames, double dt, const std::vector<int>& feet, float s) {
  ContactStats st;
  for (int j : feet) {
    float floor = 1e30f;
    for (int f = 0; f < frames; ++f) floor = std::min(floor, src[f * J + static_cast<std::size_t>(j)].y);
    std::vector<char> contact(static_cast<std::size_t>(frames), 0);
    for (int f = 0; f < frames; ++f) {
      const glm::vec3 p = src[f * J + static_cast<std::size_t>(j)];
      const int g = f + 1 < frames ? f + 1 : f - 1;
      const glm::vec3 q = src[static_cast<std::size_t>(g) * J + static_cast<std::size_t>(j)];
      const double v = std::hypot(double(q.x - p.x), double(q.z - p.z)) / dt;
      contact[static_cast<std::size_t>(f)] = (p.y - floor) < 0.04f && v < 0.35;
    }
    for (int f = 0; f < frames;) {
      if (!contact[static_cast<std::size_t>(f)]) {
        ++f;
        continue;
      }
      int e = f;
      while (e + 1 < frames && contact[static_cast<std::size_t>(e + 1)]) ++e;
      double slide = 0.0, src_slide = 0.0;
      for (int k = f; k <= e; ++k) {
        const glm::vec3 a = src[k * J + static_cast<std::size_t>(j)], b = tgt[k * J + static_cast<std::size_t>(j)];
        const double h = 100.0 * std::fabs(double(b.y) - double(s) * double(a.y));
        st.height_err_mean_cm += h;
        st.height_err_max_cm = std::max(st.height_err_max_cm, h);
        ++st.contact_frames;
        if (k > f) {
          const glm::vec3 a0 = src[(k - 1) * J + static_cast<std::size_t>(j)],
                          b0 = tgt[(k - 1) * J + static_cast<std::size_t>(j)];
          slide += 100.0 * std::hypot(double(b.x - b0.x), double(b.z - b0.z));
          src_slide += 100.0 * double(s) * std::hypot(double(a.x - a0.x), double(a.z - a0.z));
        }
      }
      if (e > f) {  // a contact of at least two frames
        ++st.contacts;
        st.slide_mean_cm += slide;
        st.slide_max_cm = std::max(st.slide_max_cm, slide);
        st.source_slide_mean_cm += src_slide;
      }
      f = e + 1;
    }
  }
  if (st.contact_frames > 0) st.height_err_mean_cm /= st.contact_frames;
  if (st.contacts > 0) {
    st.slide_mean_cm /= st.contacts;
    st.source_slide_mean_cm /= st.contacts;
  }
  return st;
}

}  // namespace

TEST_CASE("contact: a walk onto a much shorter and a much taller skeleton keeps feet planted") {
  upe_test::TrainedModels models;
  // The shipped models/ are part of the repository: missing ones are a failure.
  REQUIRE_MESSAGE(upe_test::load_trained_models(models), "trained models not found (models/ or UPE_MODELS_DIR)");
  struct Walk {
    const char* shared;
    const char* fixture;
    int first;  // frames to skip (cgspeed's synthetic T-pose frame 0)
    // Bounds (cm) for scale 1, 0.6 and 1.5: foot height error mean, max; slide per contact mean, max; and
    // for the module-less (mapped by name) decode of the same target: height error mean, slide mean.
    double bounds[3][6];
  };
  // Measured (models/ of 2026-12-15, round 3: core with L_dis, cmu_mb continued with Daz motion
  // transferred onto it; contacts, refiner and leg IK on, 30 Hz):
  //   cmu_mb walk_trial_unidentified (117 frames, 9 contacts): x1 1.30 / 4.23, 0.75 / 1.65 (source's own
  //   slide 2.78), mapped 1.56, 0.99; x0.6 0.78 / 2.54, 0.45 / 0.99, mapped 0.93, 0.59; x1.5 1.94 / 6.35,
  //   1.12 / 2.48, mapped 2.34, 1.49. (Round 2: mapped height 3.23 at x1. With the first-round cmu_mb
  //   module, IK off by 4.6 cm, the slide was 7.31 cm per contact with leg IK and 9.46 without: the pins
  //   held, but the leash dragged them after predictions more than 0.3 x root height away.)
  //   m21 female-walk (125 frames, 8 contacts): x1 1.64 / 3.50, 1.16 / 1.79 (source 3.08), mapped 1.20,
  //   1.21; x0.6 0.98 / 2.10, 0.70 / 1.08, mapped 0.72, 0.73; x1.5 2.46 / 5.26, 1.74 / 2.69, mapped 1.80,
  //   1.81. (Round 2: mapped height 0.72 at x1.)
  // Bounds: about 1.3x those.
  const Walk walks[] = {
      {"cmu_mocap/mb_friendly_2010/walk_trial_unidentified.bvh",
       "../../examples/data/cmu_mb_walk_02_01.bvh",
       1,
       {{1.7, 5.5, 1.0, 2.2, 2.1, 1.3}, {1.0, 3.3, 0.6, 1.3, 1.2, 0.8}, {2.5, 8.3, 1.5, 3.3, 3.1, 2.0}}},
      {"cmu_mocap/m21_reduced_60fps/female-walk.bvh",
       "m21_walk.bvh",
       0,
       {{2.2, 4.6, 1.5, 2.4, 1.6, 1.6}, {1.3, 2.8, 0.9, 1.4, 0.95, 0.95}, {3.2, 6.9, 2.3, 3.5, 2.4, 2.4}}},
  };
  int tested = 0;
  for (const Walk& w : walks) {
    upe::Skeleton skel;
    upe::Motion full;
    const std::string path = upe_test::load_clip(w.shared, w.fixture, skel, full);
    REQUIRE(!path.empty());
    const upe::TopologyModel* mod = models.for_skeleton(skel);
    if (mod == nullptr) {
      MESSAGE("no module for " << path << ": skipped");
      continue;
    }
    ++tested;
    CAPTURE(path);
    const upe::Motion clip = upe_test::subsample(full, upe_test::step_for_30hz(full), 1000, w.first);
    upe::JointMap map;
    REQUIRE(upe::map_joints_by_name(skel, {}, map).is_ok());
    std::vector<int> feet;
    for (const char* n : {"left_ankle", "right_ankle", "left_foot", "right_foot"})
      if (map[n] >= 0) feet.push_back(map[n]);
    REQUIRE(feet.size() >= 2);
    const std::size_t J = static_cast<std::size_t>(skel.joint_count());
    const int F = clip.frame_count;
    const std::vector<glm::vec3> src = upe_test::clip_world(skel, clip);
    REQUIRE(!src.empty());
    const float scales[3] = {1.0f, 0.6f, 1.5f};
    for (int ci = 0; ci < 3; ++ci) {
      const float scale = scales[ci];
      const double* bound = w.bounds[ci];
      CAPTURE(scale);
      upe::Skeleton t = skel;
      for (auto& v : t.rest_translations) v *= scale;
      std::vector<float> offsets(mod->anchor_offsets().begin(), mod->anchor_offsets().end());
      for (float& v : offsets) v *= scale;
      upe::RetargetOptions opt;
      upe::RetargetContext ctx;
      REQUIRE(upe::RetargetContext::create(models.core, mod, mod, 1, opt, ctx, &skel, &t, offsets).is_ok());
      CHECK(ctx.root_scale() == doctest::Approx(scale).epsilon(1e-4));
      upe::Motion out;
      out.frame_count = F;
      out.joint_count = skel.joint_count();
      out.local_rotations.resize(J * static_cast<std::size_t>(F));
      out.root_translations.resize(static_cast<std::size_t>(F));
      for (int f = 0; f < F; ++f)
        REQUIRE(ctx.retarget(clip.frame_rotations(f),
                             upe::Span<const glm::vec3>(&clip.root_translations[static_cast<std::size_t>(f)], 1),
                             upe::Span<glm::quat>(out.local_rotations.data() + f * J, J),
                             upe::Span<glm::vec3>(&out.root_translations[static_cast<std::size_t>(f)], 1))
                    .is_ok());
      const std::vector<glm::vec3> tgt = upe_test::clip_world(t, out);
      const ContactStats s = contact_stats(src, tgt, J, F, clip.frame_time, feet, scale);
      // The same skeleton decoded without its module (anchor + refiner, mapped by name): reported.
      {
        upe::RetargetContext enc;
        REQUIRE(upe::RetargetContext::create(models.core, mod, nullptr, 1, opt, enc, &skel).is_ok());
        upe::MappedTargetContext mc;
        REQUIRE(upe::MappedTargetContext::create(models.core, t, map, 1, {}, mc, enc.source_root_height()).is_ok());
        upe::Motion mo = out;
        std::vector<float> lat(static_cast<std::size_t>(models.core.latent_size()));
        for (int f = 0; f < F; ++f) {
          upe::RootMotion m;
          upe::RootFrame fr;
          REQUIRE(enc.encode(clip.frame_rotations(f),
                             upe::Span<const glm::vec3>(&clip.root_translations[static_cast<std::size_t>(f)], 1), lat,
                             upe::Span<upe::RootMotion>(&m, 1), 1, upe::Span<upe::RootFrame>(&fr, 1))
                      .is_ok());
          REQUIRE(mc.decode(lat, upe::Span<const upe::RootMotion>(&m, 1),
                            upe::Span<glm::quat>(mo.local_rotations.data() + f * J, J),
                            upe::Span<glm::vec3>(&mo.root_translations[static_cast<std::size_t>(f)], 1), 1,
                            upe::Span<const upe::RootFrame>(&fr, 1))
                      .is_ok());
        }
        const ContactStats ms = contact_stats(src, upe_test::clip_world(t, mo), J, F, clip.frame_time, feet, scale);
        char line[300];
        std::snprintf(line, sizeof line,
                      "  same target without its module (mapped by name): foot height error %.2f cm mean, %.2f max; "
                      "slide %.2f cm per contact mean, %.2f max",
                      ms.height_err_mean_cm, ms.height_err_max_cm, ms.slide_mean_cm, ms.slide_max_cm);
        MESSAGE(line);
        CHECK(ms.height_err_mean_cm <= bound[4]);
        CHECK(ms.slide_mean_cm <= bound[5]);
      }
      char line[400];
      std::snprintf(line, sizeof line,
                    "%s (%s) -> x%.2f: %d contacts (%d frames); foot height error %.2f cm mean, %.2f max; slide "
                    "%.2f cm per contact mean, %.2f max (source's own x scale: %.2f)",
                    path.c_str(), mod->name().c_str(), double(scale), s.contacts, s.contact_frames,
                    s.height_err_mean_cm, s.height_err_max_cm, s.slide_mean_cm, s.slide_max_cm, s.source_slide_mean_cm);
      MESSAGE(line);
      CHECK(s.contacts >= 2);
      CHECK(s.height_err_mean_cm <= bound[0]);
      CHECK(s.height_err_max_cm <= bound[1]);
      CHECK(s.slide_mean_cm <= bound[2]);
      CHECK(s.slide_max_cm <= bound[3]);
    }
  }
  if (tested == 0) MESSAGE("no walk with a module: contact bounds not checked");
}
