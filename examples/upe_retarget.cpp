// upe-retarget: retarget a BVH clip onto another skeleton and write BVH.
//
//   upe-retarget SOURCE.bvh --to TARGET.bvh -o OUT.bvh [--models DIR] [--core FILE]
//                [--no-refine] [--frames N]
//
// Modules: every topology module (*.upew, kind "topology") in --models (default
// models/) is loaded; the source and target skeletons each pick the module
// whose SKEL joint names equal theirs. The target's own rest offsets (its
// proportions) are used for the IK network and the refiner. Prints the
// per-stage time per frame. glTF targets need presets (not exported yet).
#include <dirent.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "upe/io/bvh.hpp"
#include "upe/io/bvh_writer.hpp"
#include "upe/retarget/retarget.hpp"

namespace {

int fail(const char* what, const upe::Status& st) {
  std::fprintf(stderr, "upe-retarget: %s: %s (%s)\n", what, st.message(), upe::error_code_name(st.code()));
  return 1;
}

std::vector<std::string> upew_files(const std::string& dir) {
  std::vector<std::string> out;
  if (DIR* d = opendir(dir.c_str())) {
    while (dirent* e = readdir(d)) {
      const std::string n = e->d_name;
      if (n.size() > 5 && n.compare(n.size() - 5, 5, ".upew") == 0 && n.find("_golden") == std::string::npos)
        out.push_back(dir + "/" + n);
    }
    closedir(d);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::string source, target, out, models = "models", core_path;
  bool refine = true;
  int max_frames = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : std::string(); };
    if (a == "--to")
      target = next();
    else if (a == "-o")
      out = next();
    else if (a == "--models")
      models = next();
    else if (a == "--core")
      core_path = next();
    else if (a == "--no-refine")
      refine = false;
    else if (a == "--frames")
      max_frames = std::atoi(next().c_str());
    else if (source.empty() && a[0] != '-')
      source = a;
    else {
      std::fprintf(stderr, "upe-retarget: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  if (source.empty() || target.empty() || out.empty()) {
    std::fprintf(stderr, "usage: upe-retarget SOURCE.bvh --to TARGET.bvh -o OUT.bvh [--models DIR] [--core FILE]\n");
    return 2;
  }
  if (target.size() > 4 && target.compare(target.size() - 4, 4, ".glb") == 0) {
    std::fprintf(stderr, "upe-retarget: glTF targets go through the presets, which are not exported yet\n");
    return 1;
  }
  if (core_path.empty()) core_path = models + "/core.upew";
  upe::CoreModel core;
  if (auto st = upe::CoreModel::load_file(core_path.c_str(), core); !st) return fail(core_path.c_str(), st);
  std::vector<std::unique_ptr<upe::TopologyModel>> modules;
  for (const std::string& f : upew_files(models)) {
    std::vector<uint8_t> bytes;
    upe::WeightsFile wf;
    if (!upe::read_file_bytes(f.c_str(), bytes) || !upe::WeightsFile::parse(bytes, wf)) continue;
    if (wf.module_kind() != "topology") continue;
    auto m = std::make_unique<upe::TopologyModel>();
    if (auto st = upe::TopologyModel::load(wf, core, *m); !st) return fail(f.c_str(), st);
    modules.push_back(std::move(m));
  }
  upe::Skeleton src_skel, tgt_skel;
  upe::Motion clip, tgt_rest;
  if (auto st = upe::read_bvh_file(source, {}, src_skel, clip); !st) return fail(source.c_str(), st);
  if (auto st = upe::read_bvh_file(target, {}, tgt_skel, tgt_rest); !st) return fail(target.c_str(), st);
  auto pick = [&](const upe::Skeleton& s) -> const upe::TopologyModel* {
    for (const auto& m : modules)
      if (m->skeleton().names == s.names) return m.get();
    return nullptr;
  };
  const upe::TopologyModel* sm = pick(src_skel);
  const upe::TopologyModel* tm = pick(tgt_skel);
  if (sm == nullptr || tm == nullptr) {
    std::fprintf(stderr, "upe-retarget: no module in %s for the %s skeleton (%d joints)\n", models.c_str(),
                 sm == nullptr ? "source" : "target", sm == nullptr ? src_skel.joint_count() : tgt_skel.joint_count());
    return 1;
  }
  upe::RetargetOptions opt;
  opt.refine = refine;
  opt.measure_timing = true;
  upe::RetargetContext ctx;
  if (auto st = upe::RetargetContext::create(core, sm, tm, 1, opt, ctx, &src_skel, &tgt_skel); !st)
    return fail("context", st);
  const int frames = max_frames > 0 && max_frames < clip.frame_count ? max_frames : clip.frame_count;
  const std::size_t jt = static_cast<std::size_t>(tgt_skel.joint_count());
  upe::Motion result;
  result.frame_count = frames;
  result.joint_count = tgt_skel.joint_count();
  result.frame_time = clip.frame_time;
  result.local_rotations.resize(static_cast<std::size_t>(frames) * jt);
  result.root_translations.resize(static_cast<std::size_t>(frames));
  upe::RetargetTiming sum;
  double worst_ik = 0.0;
  for (int f = 0; f < frames; ++f) {
    const glm::vec3 root = clip.root_translations[static_cast<std::size_t>(f)];
    upe::Span<glm::quat> rot(result.local_rotations.data() + static_cast<std::size_t>(f) * jt, jt);
    if (auto st = ctx.retarget(clip.frame_rotations(f), upe::Span<const glm::vec3>(&root, 1), rot,
                               upe::Span<glm::vec3>(&result.root_translations[static_cast<std::size_t>(f)], 1));
        !st)
      return fail("retarget", st);
    const upe::RetargetTiming& t = ctx.timing();
    sum.fk_normalise += t.fk_normalise;
    sum.f += t.f;
    sum.encoder += t.encoder;
    sum.pose_decoder += t.pose_decoder;
    sum.g += t.g;
    sum.ik_net += t.ik_net;
    sum.refine += t.refine;
    sum.root += t.root;
    if (refine) worst_ik = std::max(worst_ik, double(ctx.ik_result(0).max_error));
  }
  if (auto st = upe::write_bvh_file(out, tgt_skel, result); !st) return fail(out.c_str(), st);
  const double k = 1.0 / frames;
  std::printf("%s (%s, %d joints) -> %s (%s, %d joints): %d frames, root scale %.3f\n", source.c_str(),
              sm->name().c_str(), src_skel.joint_count(), target.c_str(), tm->name().c_str(), tgt_skel.joint_count(),
              frames, double(ctx.root_scale()));
  std::printf("per frame, microseconds (%s MLP kernels):\n", upe::Mlp::backend_name());
  std::printf(
      "  fk+normalise %8.1f\n  f            %8.1f\n  encoder      %8.1f\n  pose_decoder %8.1f\n"
      "  g            %8.1f\n  ik network   %8.1f\n  refiner      %8.1f\n  root motion  %8.1f\n"
      "  total        %8.1f\n",
      sum.fk_normalise * k, sum.f * k, sum.encoder * k, sum.pose_decoder * k, sum.g * k, sum.ik_net * k, sum.refine * k,
      sum.root * k, sum.total() * k);
  if (refine) std::printf("refiner: worst joint off its g target %.3f cm\n", worst_ik * 100.0);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}
