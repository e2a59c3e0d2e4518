// The gradient IK refiner on the 31-joint CMU skeleton (+ End Sites), warm
// started from the previous frame's solution: the per-frame engine case.
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/ik/ik_refiner.hpp"
#include "upe/io/bvh.hpp"

namespace {

void BM_IkRefiner(benchmark::State& state) {
  upe::Skeleton skel;
  upe::Motion clip;
  upe::BvhOptions options;
  options.keep_end_sites = state.range(0) != 0;
  if (!upe::read_bvh_file(std::string(UPE_BENCH_DATA_DIR) + "/bvh/mb2010_01_01.bvh", options, skel, clip)) {
    state.SkipWithError("cannot read the BVH fixture");
    return;
  }
  // Targets: FK of every captured frame.
  const std::size_t n = static_cast<std::size_t>(skel.joint_count());
  std::vector<glm::vec3> targets(n * static_cast<std::size_t>(clip.frame_count));
  upe::FkJob fk;
  fk.skeleton = &skel;
  fk.batch = clip.frame_count;
  fk.local_rotations = clip.local_rotations;
  fk.root_translations = clip.root_translations;
  fk.world_positions = targets;
  upe::IkSettings settings;
  settings.tolerance = 1e-5f;
  upe::IkRefiner ik;
  upe::IkContext ctx;
  if (!fk.run() || !upe::IkRefiner::create(skel, settings, {}, {}, ik) || !upe::IkContext::create(ik, ctx)) {
    state.SkipWithError("setup failed");
    return;
  }
  std::vector<glm::quat> solution(n);
  long iterations = 0, solves = 0;
  int f = 2;  // frames 0/1: cgspeed's T-pose and the first captured frame
  for (auto _ : state) {
    state.PauseTiming();
    const upe::Span<const glm::quat> previous = clip.frame_rotations(f - 1);
    solution.assign(previous.begin(), previous.end());
    glm::vec3 root = clip.root_translations[static_cast<std::size_t>(f)];
    const upe::Span<const glm::vec3> frame_targets(targets.data() + n * static_cast<std::size_t>(f), n);
    state.ResumeTiming();
    upe::IkResult result;
    if (!ik.run(ctx, frame_targets, solution, root, &result)) state.SkipWithError("ik failed");
    benchmark::DoNotOptimize(solution.data());
    iterations += result.iterations;
    ++solves;
    f = f + 1 < clip.frame_count ? f + 1 : 2;
  }
  state.counters["joints"] = static_cast<double>(n);
  state.counters["iterations"] = static_cast<double>(iterations) / static_cast<double>(solves);
}

}  // namespace

BENCHMARK(BM_IkRefiner)->ArgName("end_sites")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
