// End-to-end per-frame retarget with the shipped models: the CMU walk of
// examples/data (MotionBuilder-friendly 31 joints + End Sites) onto the m21
// skeleton, every stage: FK + normalise, f, encoder, pose decoder, g, neural
// IK, refiner (warm-started from the previous frame), root motion.
//
// One character, and 64 characters batched, each playing the clip from its
// own phase; every benchmark iteration is one engine frame (all characters
// advance one clip frame). Weights as shipped (bf16) and re-encoded as f32 at
// load (exact widening: the same numbers, twice the bytes). Hot runs frames
// back to back; cold evicts the caches before every frame (as with other
// engine work in between).
//
// Per-stage counters come from RetargetContext's own timing (steady_clock,
// wall time): on a loaded machine they exceed the CPU time the benchmark
// reports. refine_iterations is the mean refiner steps per character.
#include <benchmark/benchmark.h>

#include <memory>
#include <string>
#include <vector>

#include "common.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/retarget.hpp"

namespace bench {
namespace {

struct RetargetSetup {
  upe::CoreModel core;
  upe::TopologyModel source, target;
  upe::Skeleton clip_skeleton;
  upe::Motion clip;
  std::string error;
};

const RetargetSetup& setup(upe::WeightStorage storage) {
  static std::unique_ptr<RetargetSetup> cache[4];
  std::unique_ptr<RetargetSetup>& s = cache[int(storage)];
  if (s) return *s;
  s = std::make_unique<RetargetSetup>();
  const std::string models = std::string(UPE_BENCH_DATA_DIR) + "/../../models/";
  const std::string clip = std::string(UPE_BENCH_DATA_DIR) + "/../../examples/data/cmu_mb_walk_02_01.bvh";
  const upe::WeightLoadOptions as{true, storage};
  upe::Status st = upe::CoreModel::load_file((models + "core_bf16.upew").c_str(), s->core, as);
  if (st) st = upe::TopologyModel::load_file((models + "cmu_mb_bf16.upew").c_str(), s->core, s->source, as);
  if (st) st = upe::TopologyModel::load_file((models + "m21_bf16.upew").c_str(), s->core, s->target, as);
  if (st) st = upe::read_bvh_file(clip, {}, s->clip_skeleton, s->clip);
  if (!st) s->error = std::string("cannot load the shipped models or the clip: ") + st.message();
  return *s;
}

void BM_Retarget(benchmark::State& state, upe::WeightStorage storage, int batch, bool cold) {
  const RetargetSetup& s = setup(storage);
  if (!s.error.empty()) {
    state.SkipWithError(s.error.c_str());
    return;
  }
  upe::RetargetOptions options;
  options.measure_timing = true;
  options.warm_start = true;
  options.frame_time = s.clip.frame_time;
  upe::RetargetContext ctx;
  if (upe::Status st =
          upe::RetargetContext::create(s.core, &s.source, &s.target, batch, options, ctx, &s.clip_skeleton);
      !st) {
    state.SkipWithError(st.message());
    return;
  }
  const std::size_t ns = std::size_t(s.source.joint_count()), nt = std::size_t(s.target.joint_count());
  const std::size_t b = std::size_t(batch);
  const int frames = s.clip.frame_count;
  std::vector<glm::quat> pose(ns * b), out(nt * b);
  std::vector<glm::vec3> roots(b), out_roots(b);
  int frame = 0;
  auto load_frame = [&] {
    for (std::size_t c = 0; c < b; ++c) {
      const int f = int((std::size_t(frame) + c * 37) % std::size_t(frames));  // each character its own phase
      const upe::Span<const glm::quat> q = s.clip.frame_rotations(f);
      for (std::size_t j = 0; j < ns; ++j) pose[c * ns + j] = q[j];
      roots[c] = s.clip.root_translations[std::size_t(f)];
    }
    if (++frame == frames) {
      frame = 0;
      ctx.reset();  // the clip loops: a new start for every character (rare: once per clip length)
    }
  };
  upe::RetargetTiming sum;
  double iterations = 0;
  long calls = 0;
  bool ok = true;
  timed_loop(state, cold, [&] {
    load_frame();
    ok &= bool(ctx.retarget(pose, roots, out, out_roots, batch));
    benchmark::DoNotOptimize(out.data());
    sum += ctx.timing();
    for (int c = 0; c < batch && c < 64; ++c) iterations += ctx.ik_result(c).iterations;
    ++calls;
  });
  if (!ok) state.SkipWithError("retarget failed");
  const double per = 1.0 / (double(calls) * double(batch));  // per character
  using C = benchmark::Counter;
  state.counters["us_per_character"] = C(double(state.iterations()) * double(batch) * 1e-6, C::kIsRate | C::kInvert);
  state.counters["fk_norm_us"] = sum.fk_normalise * per;
  state.counters["f_us"] = sum.f * per;
  state.counters["enc_us"] = sum.encoder * per;
  state.counters["dec_us"] = sum.pose_decoder * per;
  state.counters["g_us"] = sum.g * per;
  state.counters["ik_net_us"] = sum.ik_net * per;
  state.counters["refine_us"] = sum.refine * per;
  state.counters["refine_iterations"] = iterations / double(calls) / double(batch < 64 ? batch : 64);
  state.SetLabel(std::string("cmu_mb -> m21, ") + upe::Mlp::backend_name() + " " + upe::storage_name(storage) +
                 " weights");
}

}  // namespace

void register_retarget_benchmarks() {
  for (bool cold : {false, true})
    for (int batch : {1, 64})
      for (upe::WeightStorage st : {upe::WeightStorage::f32, upe::WeightStorage::bf16, upe::WeightStorage::bf16_dot}) {
        const std::string name = std::string("Retarget/") + upe::storage_name(st) + "/batch:" + std::to_string(batch) +
                                 (cold ? "/cold" : "/hot");
        auto* r = benchmark::RegisterBenchmark(
            name.c_str(), [st, batch, cold](benchmark::State& state) { BM_Retarget(state, st, batch, cold); });
        r->Unit(benchmark::kMicrosecond);
        if (cold) r->UseManualTime()->Iterations(batch == 1 ? 300 : 40);
      }
}

}  // namespace bench
