// upe-eval: the neural IK table of a topology module on BVH takes, using only
// the C++ runtime: MLP alone and MLP + gradient refiner.
//
//   upe-eval --module FILE --bvh DIR [--core FILE] [--json FILE] [--max-frames N]
//            [--storage f32|f16|bf16|bf16-dot]
//
// --storage re-encodes the module's weights at load (WeightLoadOptions), so
// one f32 file measures what 16-bit storage costs in accuracy.
// For every *.bvh in DIR whose skeleton matches the module (same joint names):
// world joints by FK -> normalised Q (the module's root / hip keys) -> ik(Q,
// the take's own rest offsets, root zeroed) -> FK -> error per joint (all
// joints, End Sites included). MPJPE in cm; acc X = fraction of frames whose
// worst joint is within X cm (training/upe_train/topology.py eval_topology).
// Note: DIR's takes are used as given; point it at held-out takes.
#include <dirent.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/retarget.hpp"

namespace {

struct Table {
  double sum_err = 0.0;
  long joints = 0, frames = 0, a10 = 0, a5 = 0, a1 = 0;
  void add(const std::vector<float>& err_cm) {
    double worst = 0.0;
    for (float e : err_cm) {
      sum_err += e;
      worst = std::max(worst, double(e));
    }
    joints += static_cast<long>(err_cm.size());
    ++frames;
    a10 += worst <= 10.0;
    a5 += worst <= 5.0;
    a1 += worst <= 1.0;
  }
  [[nodiscard]] std::string json() const {
    char b[256];
    const double f = frames > 0 ? double(frames) : 1.0;
    std::snprintf(b, sizeof b, "{\"mpjpe_cm\": %.6g, \"acc10\": %.6g, \"acc5\": %.6g, \"acc1\": %.6g, \"frames\": %ld}",
                  joints > 0 ? sum_err / double(joints) : 0.0, double(a10) / f, double(a5) / f, double(a1) / f, frames);
    return b;
  }
};

int fail(const char* what, const upe::Status& st) {
  std::fprintf(stderr, "upe-eval: %s: %s\n", what, st.message());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string module, dir, core_path, json;
  long max_frames = -1;
  upe::WeightLoadOptions load;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : std::string(); };
    if (a == "--module")
      module = next();
    else if (a == "--bvh")
      dir = next();
    else if (a == "--core")
      core_path = next();
    else if (a == "--json")
      json = next();
    else if (a == "--max-frames")
      max_frames = std::atol(next().c_str());
    else if (a == "--storage") {
      const std::string v = next();
      load.convert = true;
      if (!upe::storage_from_name(v, load.storage)) {
        std::fprintf(stderr, "upe-eval: --storage takes f32, f16, bf16 or bf16-dot, not '%s'\n", v.c_str());
        return 2;
      }
    } else {
      std::fprintf(stderr, "upe-eval: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  if (module.empty() || dir.empty()) {
    std::fprintf(stderr,
                 "usage: upe-eval --module FILE --bvh DIR [--core FILE] [--json FILE] [--max-frames N] "
                 "[--storage f32|f16|bf16|bf16-dot]\n");
    return 2;
  }
  if (core_path.empty()) core_path = module.substr(0, module.find_last_of('/') + 1) + "core.upew";
  upe::CoreModel core;
  upe::TopologyModel mod;
  if (auto st = upe::CoreModel::load_file(core_path.c_str(), core); !st) return fail(core_path.c_str(), st);
  if (auto st = upe::TopologyModel::load_file(module.c_str(), core, mod, load); !st) return fail(module.c_str(), st);
  std::vector<std::string> files;
  if (DIR* d = opendir(dir.c_str())) {
    while (dirent* e = readdir(d)) {
      const std::string n = e->d_name;
      if (n.size() > 4 && n.compare(n.size() - 4, 4, ".bvh") == 0) files.push_back(dir + "/" + n);
    }
    closedir(d);
  }
  std::sort(files.begin(), files.end());
  Table mlp, refined;
  double refine_us = 0.0, net_us = 0.0;
  long solves = 0;
  const std::size_t J = static_cast<std::size_t>(mod.joint_count());
  for (const std::string& f : files) {
    upe::Skeleton s;
    upe::Motion m;
    if (auto st = upe::read_bvh_file(f, {}, s, m); !st) return fail(f.c_str(), st);
    if (s.names != mod.skeleton().names) continue;
    upe::RetargetOptions opt;
    opt.measure_timing = true;
    // Exact targets (the take's own joints): solve to 0.1 mm, do not stop on slow progress.
    opt.ik.max_iterations = 10;
    opt.ik.min_relative_decrease = 1e-4f;
    upe::RetargetContext ctx;
    if (auto st = upe::RetargetContext::create(core, nullptr, &mod, 1, opt, ctx, nullptr, &s); !st)
      return fail("context", st);
    upe::Skeleton ks = s;  // the take's offsets, root at the origin
    ks.rest_translations[0] = glm::vec3(0.0f);
    std::vector<glm::vec3> world(J), pos(J);
    std::vector<float> q(3 * J), err(J);
    std::vector<glm::quat> R(J);
    for (int t = 0; t < m.frame_count && (max_frames < 0 || mlp.frames < max_frames); ++t) {
      const glm::vec3 root = m.root_translations[static_cast<std::size_t>(t)];
      upe::FkJob fk{&s, 1, m.frame_rotations(t), upe::Span<const glm::vec3>(&root, 1), {}, world, {}};
      if (auto st = fk.run(); !st) return fail("fk", st);
      upe::RootFrame fr;
      if (auto st = upe::normalise_pose(world, mod.root(), mod.left_hip(), mod.right_hip(), q, fr); !st)
        return fail("normalise", st);
      for (int pass = 0; pass < 2; ++pass) {
        if (auto st = ctx.solve_ik(q, R, pass == 1); !st) return fail("ik", st);
        const glm::vec3 zero(0.0f);
        upe::FkJob k2{&ks, 1, R, upe::Span<const glm::vec3>(&zero, 1), {}, pos, {}};
        if (auto st = k2.run(); !st) return fail("fk", st);
        for (std::size_t j = 0; j < J; ++j)
          err[j] = 100.0f * glm::length(pos[j] - glm::vec3(q[3 * j], q[3 * j + 1], q[3 * j + 2]));
        (pass == 0 ? mlp : refined).add(err);
        if (pass == 1) {
          refine_us += ctx.timing().refine;
          net_us += ctx.timing().ik_net;
          ++solves;
        }
      }
    }
  }
  if (mlp.frames == 0) {
    std::fprintf(stderr, "upe-eval: no take in %s matches module '%s'\n", dir.c_str(), mod.name().c_str());
    return 1;
  }
  const std::string out = "{\"mlp\": " + mlp.json() + ", \"refined\": " + refined.json() + "}";
  std::printf("module %s (%zu joints), %ld frames\n", mod.name().c_str(), J, mlp.frames);
  std::printf("%-10s %10s %8s %8s %8s\n", "", "MPJPE cm", "acc@10", "acc@5", "acc@1");
  for (int i = 0; i < 2; ++i) {
    const Table& t = i == 0 ? mlp : refined;
    const double fr = double(t.frames);
    std::printf("%-10s %10.4f %8.4f %8.4f %8.4f\n", i == 0 ? "MLP" : "MLP+refine", t.sum_err / double(t.joints),
                double(t.a10) / fr, double(t.a5) / fr, double(t.a1) / fr);
  }
  std::printf("per frame: ik network %.1f us, refiner %.1f us (one core)\n", net_us / double(solves),
              refine_us / double(solves));
  std::printf("%s\n", out.c_str());
  if (!json.empty()) {
    std::FILE* fj = std::fopen(json.c_str(), "w");
    if (fj == nullptr) return fail(json.c_str(), upe::Status::error(upe::ErrorCode::io_error, "cannot write"));
    std::fprintf(fj, "%s\n", out.c_str());
    std::fclose(fj);
  }
  return 0;
}
