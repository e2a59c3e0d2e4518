// What 16-bit weights and the bf16 dot product cost in accuracy, end to end:
// the held-out m21 walk retargeted m21 -> m21 (source and target modules from
// the f32 files models/core.upew + models/m21.upew) with the weights kept f32,
// re-encoded at load as f16 / bf16, and run as bf16_dot. Error = world joints
// (FK of the output rotations + root) against the f32 run, in cm. Bounds:
// measured with models/ of 2026-12-15 (printed below), asserted at ~2x + 0.05.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "test_sequence_models.hpp"
#include "upe/fk.hpp"
#include "upe/retarget/retarget.hpp"

namespace {

struct Run {
  std::vector<glm::vec3> world;  // frames * joints
};

Run retarget_clip(upe::WeightStorage storage, bool convert, const upe::Skeleton& s, const upe::Motion& m) {
  const std::string dir = std::string(UPE_TEST_DATA_DIR) + "/../../models/";
  const upe::WeightLoadOptions load{convert, storage};
  upe::CoreModel core;
  upe::TopologyModel mod;
  REQUIRE(upe::CoreModel::load_file((dir + "core.upew").c_str(), core, load).is_ok());
  REQUIRE(upe::TopologyModel::load_file((dir + "m21.upew").c_str(), core, mod, load).is_ok());
  upe::RetargetOptions opt;
  opt.warm_start = true;
  opt.frame_time = m.frame_time;
  upe::RetargetContext ctx;
  REQUIRE(upe::RetargetContext::create(core, &mod, &mod, 1, opt, ctx, &s, &s).is_ok());
  const std::size_t J = std::size_t(s.joint_count());
  std::vector<glm::quat> out(J);
  std::vector<glm::vec3> root(1), out_root(1), world(J);
  Run r;
  for (int f = 0; f < m.frame_count; ++f) {
    root[0] = m.root_translations[std::size_t(f)];
    REQUIRE(ctx.retarget(m.frame_rotations(f), root, out, out_root, 1).is_ok());
    upe::FkJob fk{&s, 1, out, out_root, {}, world, {}};
    REQUIRE(fk.run().is_ok());
    r.world.insert(r.world.end(), world.begin(), world.end());
  }
  return r;
}

}  // namespace

TEST_CASE("precision: 16-bit weights and bf16 dot products against f32, end to end (m21 -> m21)") {
  upe::Skeleton s;
  upe::Motion full;
  REQUIRE(!upe_test::load_clip("cmu_mocap/m21_reduced_60fps/female-walk.bvh", "m21_walk.bvh", s, full).empty());
  const upe::Motion m = upe_test::subsample(full, upe_test::step_for_30hz(full), 60);
  const Run ref = retarget_clip(upe::WeightStorage::f32, false, s, m);
  struct Case {
    upe::WeightStorage storage;
    double mean_measured_cm, max_measured_cm;
  };
  const Case cases[] = {{upe::WeightStorage::f16, 0.0034, 0.011},
                        {upe::WeightStorage::bf16, 0.036, 0.20},
                        {upe::WeightStorage::bf16_dot, 0.064, 0.28}};
  for (const Case& c : cases) {
    const Run got = retarget_clip(c.storage, true, s, m);
    REQUIRE(got.world.size() == ref.world.size());
    double sum = 0, worst = 0;
    for (std::size_t i = 0; i < ref.world.size(); ++i) {
      const double e = 100.0 * double(glm::length(got.world[i] - ref.world[i]));
      sum += e;
      worst = std::max(worst, e);
    }
    const double mean = sum / double(ref.world.size());
    MESSAGE(std::string(upe::storage_name(c.storage))
            << " vs f32: mean " << mean << " cm, max " << worst << " cm over " << m.frame_count << " frames");
    CAPTURE(std::string(upe::storage_name(c.storage)));
    CHECK(mean <= 2.0 * c.mean_measured_cm + 0.05);
    CHECK(worst <= 2.0 * c.max_measured_cm + 0.05);
    CHECK(mean > 0.0);  // the weights really were re-encoded
  }
}
