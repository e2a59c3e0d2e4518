// End-to-end per-frame retarget with the shipped models (CMU Motionbuilder
// 31-joint source onto the m21 skeleton): FK + normalise, f, encoder, pose
// decoder, g, neural IK, refiner, root; one character and 64 batched.
// Per-stage times come from RetargetContext's own timing (steady_clock, so
// wall time: on a loaded machine they exceed the CPU time Google Benchmark reports).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <string>
#include <vector>

#include "upe/retarget/retarget.hpp"

namespace {

void BM_Retarget(benchmark::State& state) {
  const int batch = static_cast<int>(state.range(0));
  const std::string dir = std::string(UPE_BENCH_DATA_DIR) + "/../../models/";
  upe::CoreModel core;
  upe::TopologyModel source, target;
  if (!upe::CoreModel::load_file((dir + "core_bf16.upew").c_str(), core) ||
      !upe::TopologyModel::load_file((dir + "cmu_mb_bf16.upew").c_str(), core, source) ||
      !upe::TopologyModel::load_file((dir + "m21_bf16.upew").c_str(), core, target)) {
    state.SkipWithError("cannot load the shipped models (models/)");
    return;
  }
  upe::RetargetOptions options;
  options.measure_timing = true;
  upe::RetargetContext ctx;
  if (!upe::RetargetContext::create(core, &source, &target, batch, options, ctx)) {
    state.SkipWithError("context creation failed");
    return;
  }
  const std::size_t ns = static_cast<std::size_t>(source.joint_count());
  const std::size_t nt = static_cast<std::size_t>(target.joint_count());
  const std::size_t b = static_cast<std::size_t>(batch);
  std::vector<glm::quat> pose(ns * b), out(nt * b);
  std::vector<glm::vec3> roots(b, glm::vec3(0, 0.95f, 0)), out_roots(b);
  for (std::size_t i = 0; i < pose.size(); ++i)
    pose[i] = upe::quat_from_axis_angle(glm::normalize(glm::vec3(1, float(i % 3), 0.5f)), 0.05f * float(i % 7));
  upe::RetargetTiming sum;
  long frames = 0;
  double iterations = 0, max_error = 0;
  for (auto _ : state) {
    if (!ctx.retarget(pose, roots, out, out_roots, batch)) state.SkipWithError("retarget failed");
    benchmark::DoNotOptimize(out.data());
    sum += ctx.timing();
    ++frames;
    for (int c = 0; c < batch && c < 64; ++c) {
      iterations += ctx.ik_result(c).iterations;
      max_error = std::max(max_error, double(ctx.ik_result(c).max_error));
    }
    for (glm::vec3& r : roots) r.z += 0.01f;
  }
  const double per = 1.0 / (double(frames) * double(batch));  // µs per character
  state.counters["us_per_character"] = benchmark::Counter(double(state.iterations()) * double(batch) * 1e-6,
                                                          benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["fk_norm_us"] = sum.fk_normalise * per;
  state.counters["f_us"] = sum.f * per;
  state.counters["enc_us"] = sum.encoder * per;
  state.counters["dec_us"] = sum.pose_decoder * per;
  state.counters["g_us"] = sum.g * per;
  state.counters["ik_net_us"] = sum.ik_net * per;
  state.counters["refine_us"] = sum.refine * per;
  state.counters["refine_iterations"] = iterations * per;
  state.counters["refine_max_error_mm"] = max_error * 1e3;
}

}  // namespace

BENCHMARK(BM_Retarget)->ArgName("batch")->Arg(1)->Arg(64)->Unit(benchmark::kMicrosecond);
