// FK of an anchor-sized (52-joint) SMPL-H-layout skeleton, one pose and 64 poses per call.
#include <benchmark/benchmark.h>

#include <vector>

#include "common.hpp"
#include "upe/fk.hpp"
#include "upe/retarget/anchor.hpp"

namespace {

upe::Skeleton make_smplh_like() {
  // The parent of each AnchorJoint (SMPL-H tree).
  static const int parents[upe::kAnchorJointCount] = {
      -1, 0,  0,  0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  9,  9,  12, 13, 14, 16, 17, 18, 19, 20, 22, 23, 20,
      25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 21, 37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50};
  upe::Skeleton s;
  for (int j = 0; j < upe::kAnchorJointCount; ++j)
    s.add_joint("j" + std::to_string(j), parents[j], {0.01f * float(j % 5), 0.1f, 0.02f * float(j % 3)});
  return s;
}

void BM_Fk(benchmark::State& state) {
  const int batch = static_cast<int>(state.range(0));
  const upe::Skeleton s = make_smplh_like();
  std::vector<glm::quat> local(std::size_t(upe::kAnchorJointCount * batch));
  for (std::size_t i = 0; i < local.size(); ++i)
    local[i] = upe::quat_from_axis_angle(glm::normalize(glm::vec3(1, float(i % 7), 2)), 0.01f * float(i));
  std::vector<glm::vec3> roots(std::size_t(batch), glm::vec3(0, 1, 0)), pos(local.size());
  std::vector<glm::quat> rot(local.size());
  upe::FkJob job;
  job.skeleton = &s;
  job.batch = batch;
  job.local_rotations = local;
  job.root_translations = roots;
  job.world_positions = pos;
  job.world_rotations = rot;
  for (auto _ : state) {
    if (!job.run()) state.SkipWithError("fk failed");
    benchmark::DoNotOptimize(pos.data());
    benchmark::ClobberMemory();
  }
  state.counters["us_per_pose"] = benchmark::Counter(double(state.iterations()) * batch * 1e-6,
                                                     benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.SetLabel(std::string("glm, compiled for ") + bench::limits().isa);
}

}  // namespace

BENCHMARK(BM_Fk)->ArgName("batch")->Arg(1)->Arg(64)->Unit(benchmark::kMicrosecond);
