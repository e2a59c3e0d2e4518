// Retargeting pipeline: golden files of the training side (every stage), model
// pairing validation, normalisation, root motion, batch == single, no
// allocation per frame.
//
// Models: every "<module>_golden.upew" in $UPE_MODELS_DIR (colon-separated
// list of directories) or, without it, in the repository's models/ directory;
// each names its core and module file (KVAL golden.core / golden.module, in
// the same directory). Without any, the model tests say so and pass.
#include <doctest/doctest.h>

#include <dirent.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/retarget/model.hpp"
#include "upe/retarget/normalise.hpp"
#include "upe/retarget/retarget.hpp"
#include "upe/weights/format.hpp"
#include "upe/weights/read_file.hpp"

namespace {

std::vector<std::string> model_dirs() {
  std::vector<std::string> dirs;
  const char* env = std::getenv("UPE_MODELS_DIR");
  std::string list = env != nullptr ? env : std::string(UPE_TEST_DATA_DIR) + "/../../models";
  std::size_t pos = 0;
  while (pos <= list.size()) {
    const std::size_t c = list.find(':', pos);
    const std::string d = list.substr(pos, c == std::string::npos ? std::string::npos : c - pos);
    if (!d.empty()) dirs.push_back(d);
    if (c == std::string::npos) break;
    pos = c + 1;
  }
  return dirs;
}

std::vector<std::string> golden_files() {
  std::vector<std::string> out;
  for (const std::string& d : model_dirs()) {
    DIR* dir = opendir(d.c_str());
    if (dir == nullptr) continue;
    while (dirent* e = readdir(dir)) {
      const std::string n = e->d_name;
      if (n.size() > 12 && n.compare(n.size() - 12, 12, "_golden.upew") == 0) out.push_back(d + "/" + n);
    }
    closedir(dir);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::string dir_of(const std::string& p) { return p.substr(0, p.find_last_of('/')); }

// A file of the repository's models/ (the tests about particular shipped files).
std::string shipped(const char* file) { return std::string(UPE_TEST_DATA_DIR) + "/../../models/" + file; }

// The shipped bf16 core and two of its modules.
struct ShippedModules {
  upe::CoreModel core;
  upe::TopologyModel a, b;
  ShippedModules(const char* a_file, const char* b_file) {
    REQUIRE(upe::CoreModel::load_file(shipped("core_bf16.upew").c_str(), core).is_ok());
    REQUIRE(upe::TopologyModel::load_file(shipped(a_file).c_str(), core, a).is_ok());
    REQUIRE(upe::TopologyModel::load_file(shipped(b_file).c_str(), core, b).is_ok());
  }
};

struct Golden {
  std::vector<uint8_t> bytes;
  upe::WeightsFile file;
  std::vector<float> get(const char* name) const {
    const upe::TensorView* t = file.find_tensor(name);
    REQUIRE_MESSAGE(t != nullptr, "golden tensor missing: " << name);
    std::vector<float> v(static_cast<std::size_t>(t->element_count()));
    REQUIRE(upe::tensor_to_f32(*t, v).is_ok());
    return v;
  }
};

// max |a - b| relative to the scale of b (max(1, max |b|)).
std::string sci(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2e", v);
  return b;
}

double rel_error(const std::vector<float>& a, const std::vector<float>& b) {
  REQUIRE(a.size() == b.size());
  double scale = 1.0, err = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    scale = std::max(scale, std::fabs(double(b[i])));
    err = std::max(err, std::fabs(double(a[i]) - double(b[i])));
  }
  return err / scale;
}

std::vector<float> run_net(const upe::NormalisedMlp& net, const std::vector<float>& in, int batch) {
  upe::MlpContext ctx;
  REQUIRE(upe::MlpContext::create(net.mlp(), batch, ctx).is_ok());
  std::vector<float> out(static_cast<std::size_t>(batch * net.output_size())), scratch(in.size());
  REQUIRE(net.run(ctx, in, out, scratch, batch).is_ok());
  return out;
}

std::vector<float> rows(const std::vector<float>& m, int n, int cols, int from, int count) {
  std::vector<float> out;
  for (int r = 0; r < n; ++r) out.insert(out.end(), m.begin() + r * cols + from, m.begin() + r * cols + from + count);
  return out;
}

}  // namespace

TEST_CASE("retarget: normalisation matches normalise.py on hand-made poses") {
  // Hips along -Z (left hip at -Z): the character faces... a = (0,0,-1): theta = atan2(1, 0) = pi/2.
  std::vector<glm::vec3> P = {{1, 1, 2}, {1, 1, 1.9f}, {1, 1, 2.1f}, {1, 2, 2}};
  std::vector<float> q(12);
  upe::RootFrame f;
  REQUIRE(upe::normalise_pose(P, 0, 1, 2, q, f).is_ok());
  CHECK(std::fabs(f.theta - 1.5707963267948966) < 1e-6);
  // Left hip goes to +X after R_y(-theta).
  CHECK(std::fabs(q[3] - 0.1f) < 1e-6f);
  CHECK(std::fabs(q[4]) < 1e-6f);
  CHECK(std::fabs(q[5]) < 1e-6f);
  CHECK(std::fabs(q[10] - 1.0f) < 1e-6f);
  // Round trip through the track.
  upe::RootFrame g = f;
  g.root += glm::dvec3(0.3, 0.1, -0.2);
  g.theta = upe::wrap_angle(f.theta + 3.0);
  const upe::RootMotion m = upe::root_motion(&f, g);
  const upe::RootFrame back = upe::advance_root(f, m, false);
  CHECK(glm::length(back.root - g.root) < 1e-6);
  CHECK(std::fabs(upe::wrap_angle(back.theta - g.theta)) < 1e-6);
  CHECK(std::fabs(upe::wrap_angle(3.5) - (3.5 - 2 * 3.14159265358979)) < 1e-9);
  CHECK(std::fabs(upe::wrap_angle(-3.14159265358979323846) - 3.14159265358979323846) < 1e-9);
  P[1].x = std::nanf("");
  CHECK(upe::normalise_pose(P, 0, 1, 2, q, f).code() == upe::ErrorCode::non_finite);
}

TEST_CASE("retarget: golden files, every stage (fp32 and 16-bit weights)") {
  const std::vector<std::string> files = golden_files();
  // The shipped models/ carry a golden file per module: none found is a failure, not a skip.
  REQUIRE_MESSAGE(files.size() >= 5, "expected the shipped *_golden.upew in models/ (or UPE_MODELS_DIR)");
  for (const std::string& path : files) {
    CAPTURE(path);
    Golden g;
    REQUIRE(upe::read_file_bytes(path.c_str(), g.bytes).is_ok());
    REQUIRE(upe::WeightsFile::parse(g.bytes, g.file).is_ok());
    REQUIRE(g.file.module_kind() == "golden");
    const std::string dir = dir_of(path);
    upe::CoreModel core;
    upe::TopologyModel mod;
    const std::string core_path = dir + "/" + std::string(g.file.value("golden.core"));
    const std::string mod_path = dir + "/" + std::string(g.file.value("golden.module"));
    upe::Status st = upe::CoreModel::load_file(core_path.c_str(), core);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    st = upe::TopologyModel::load_file(mod_path.c_str(), core, mod);
    REQUIRE_MESSAGE(st.is_ok(), st.message());
    const bool half =
        core.encoder().storage() != upe::WeightStorage::f32 || mod.to_anchor().storage() != upe::WeightStorage::f32;
    // Stated tolerances (max abs error / max(1, max |golden|)); see the report.
    const double tol = half ? 2e-4 : 5e-5;
    const int N = std::atoi(std::string(g.file.value("golden.frames")).c_str());
    const int J = mod.joint_count();
    REQUIRE(N >= 1);
    // Normalisation and root track.
    const std::vector<float> world = g.get("golden.world_joints");
    std::vector<float> Q(static_cast<std::size_t>(N * J * 3));
    std::vector<float> track;
    upe::RootFrame prev, cur, start;
    for (int t = 0; t < N; ++t) {
      std::vector<glm::vec3> P(static_cast<std::size_t>(J));
      for (int j = 0; j < J; ++j)
        P[static_cast<std::size_t>(j)] = {world[static_cast<std::size_t>((t * J + j) * 3)],
                                          world[static_cast<std::size_t>((t * J + j) * 3 + 1)],
                                          world[static_cast<std::size_t>((t * J + j) * 3 + 2)]};
      REQUIRE(upe::normalise_pose(P, mod.root(), mod.left_hip(), mod.right_hip(),
                                  upe::Span<float>(Q.data() + t * J * 3, static_cast<std::size_t>(J * 3)), cur)
                  .is_ok());
      const upe::RootMotion m = upe::root_motion(t == 0 ? nullptr : &prev, cur);
      track.insert(track.end(), {m.dx, m.dz, m.dtheta, m.h});
      if (t == 0) start = cur;
      prev = cur;
    }
    const double e_norm = rel_error(Q, g.get("golden.joints"));
    const double e_track = rel_error(track, g.get("golden.root_track"));
    const std::vector<float> gs = g.get("golden.start");
    CHECK(std::fabs(start.root.x - gs[0]) < 1e-5);
    CHECK(std::fabs(start.root.z - gs[1]) < 1e-5);
    CHECK(std::fabs(start.theta - gs[2]) < 1e-5);
    // Networks, each fed the golden input of its stage.
    const int Z = core.z_dim(), S = core.shape_dim(), Pd = core.proj_dim();
    const std::vector<float> A = run_net(mod.to_anchor(), g.get("golden.joints"), N);
    const std::vector<float> enc = run_net(core.encoder(), g.get("golden.anchor"), N);
    const std::vector<float> zo = rows(g.get("golden.encoder_out"), N, Z + S, Z, S);
    const std::vector<float> off = run_net(core.offset_decoder(), zo, N);
    const std::vector<float> proj_own = run_net(core.offset_proj(), g.get("golden.offsets"), N);
    const std::vector<float> tgt_off = g.get("golden.target_offsets");
    CHECK(rel_error(std::vector<float>(mod.anchor_offsets().begin(), mod.anchor_offsets().end()), tgt_off) == 0.0);
    const std::vector<float> proj_t = run_net(core.offset_proj(), tgt_off, 1);
    std::vector<float> dec_own, dec_t;
    const std::vector<float> z = g.get("golden.z"), po = g.get("golden.proj_own"), pt = g.get("golden.proj_target");
    for (int t = 0; t < N; ++t) {
      dec_own.insert(dec_own.end(), z.begin() + t * Z, z.begin() + (t + 1) * Z);
      dec_own.insert(dec_own.end(), po.begin() + t * Pd, po.begin() + (t + 1) * Pd);
      dec_t.insert(dec_t.end(), z.begin() + t * Z, z.begin() + (t + 1) * Z);
      dec_t.insert(dec_t.end(), pt.begin(), pt.end());
    }
    const std::vector<float> rec = run_net(core.pose_decoder(), dec_own, N);
    const std::vector<float> At = run_net(core.pose_decoder(), dec_t, N);
    const std::vector<float> G = run_net(mod.from_anchor(), g.get("golden.anchor_target"), N);
    const std::vector<float> ik_off = g.get("golden.ik_offsets");
    std::vector<float> ik_in, ik_in_q;
    const std::vector<float> gG = g.get("golden.g"), gQ = g.get("golden.joints");
    for (int t = 0; t < N; ++t) {
      ik_in.insert(ik_in.end(), gG.begin() + t * J * 3, gG.begin() + (t + 1) * J * 3);
      ik_in.insert(ik_in.end(), ik_off.begin(), ik_off.end());
      ik_in_q.insert(ik_in_q.end(), gQ.begin() + t * J * 3, gQ.begin() + (t + 1) * J * 3);
      ik_in_q.insert(ik_in_q.end(), ik_off.begin(), ik_off.end());
    }
    const std::vector<float> r6 = run_net(mod.ik(), ik_in, N);
    const std::vector<float> r6q = run_net(mod.ik(), ik_in_q, N);
    // FK of the 6D output on the ik offsets, root at the origin (the golden "fk").
    const std::vector<float> gr6 = g.get("golden.r6");
    std::vector<float> fk_out;
    upe::Skeleton ks = mod.skeleton();
    ks.rest_translations[0] = glm::vec3(0.0f);
    for (int t = 0; t < N; ++t) {
      std::vector<glm::quat> R(static_cast<std::size_t>(J));
      mod.local_rotations_from_6d(&gr6[static_cast<std::size_t>(t * J * 6)], R.data());  // ik.frame applied
      std::vector<glm::vec3> p(static_cast<std::size_t>(J));
      const glm::vec3 zero(0.0f);
      upe::FkJob fk{&ks, 1, R, upe::Span<const glm::vec3>(&zero, 1), {}, p, {}};
      REQUIRE(fk.run().is_ok());
      for (const glm::vec3& v : p) fk_out.insert(fk_out.end(), {v.x, v.y, v.z});
    }
    const double errs[] = {rel_error(A, g.get("golden.anchor")),
                           rel_error(enc, g.get("golden.encoder_out")),
                           rel_error(off, g.get("golden.offsets")),
                           rel_error(proj_own, po),
                           rel_error(proj_t, pt),
                           rel_error(rec, g.get("golden.anchor_rec")),
                           rel_error(At, g.get("golden.anchor_target")),
                           rel_error(G, gG),
                           rel_error(r6, gr6),
                           rel_error(r6q, g.get("golden.r6_joints")),
                           rel_error(fk_out, g.get("golden.fk"))};
    const char* names[] = {"f",
                           "encoder",
                           "offset_decoder",
                           "offset_proj(own)",
                           "offset_proj(target)",
                           "pose_decoder(own)",
                           "pose_decoder(target)",
                           "g",
                           "ik",
                           "ik(joints)",
                           "fk(6D)"};
    CHECK(e_norm <= 1e-6);
    CHECK(e_track <= 1e-6);
    std::string report = "normalise " + sci(e_norm) + ", track " + sci(e_track);
    for (int i = 0; i < 11; ++i) {
      CAPTURE(names[i]);
      CHECK(errs[i] <= tol);
      report += std::string(", ") + names[i] + " " + sci(errs[i]);
    }
    // End to end through the context (source = target = the module, no refiner):
    // g's joints and the rotations must match the golden g / r6.
    upe::RetargetOptions opt;
    opt.refine = false;
    upe::RetargetContext ctx;
    REQUIRE(upe::RetargetContext::create(core, &mod, &mod, 1, opt, ctx).is_ok());
    CHECK(ctx.root_scale() == 1.0f);
    std::vector<float> latent(static_cast<std::size_t>(core.latent_size()));
    double e2e_g = 0.0, e2e_r = 0.0;
    for (int t = 0; t < N; ++t) {
      std::vector<glm::vec3> P(static_cast<std::size_t>(J));
      for (int j = 0; j < J; ++j)
        P[static_cast<std::size_t>(j)] = {world[static_cast<std::size_t>((t * J + j) * 3)],
                                          world[static_cast<std::size_t>((t * J + j) * 3 + 1)],
                                          world[static_cast<std::size_t>((t * J + j) * 3 + 2)]};
      upe::RootMotion m;
      upe::RootFrame fr;
      REQUIRE(ctx.encode_positions(P, latent, upe::Span<upe::RootMotion>(&m, 1), 1, upe::Span<upe::RootFrame>(&fr, 1))
                  .is_ok());
      std::vector<glm::quat> R(static_cast<std::size_t>(J));
      glm::vec3 root;
      REQUIRE(ctx.decode(latent, upe::Span<const upe::RootMotion>(&m, 1), R, upe::Span<glm::vec3>(&root, 1), 1,
                         upe::Span<const upe::RootFrame>(&fr, 1))
                  .is_ok());
      const upe::Span<const float> q = ctx.predicted_target_joints(0);
      e2e_g = std::max(e2e_g, rel_error(std::vector<float>(q.begin(), q.end()),
                                        std::vector<float>(gG.begin() + t * J * 3, gG.begin() + (t + 1) * J * 3)));
      // Root: facing applied; compare the rest in the normalised frame.
      R[0] = glm::normalize(upe::quat_y(-fr.theta) * R[0]);
      std::vector<glm::quat> want(static_cast<std::size_t>(J));
      mod.local_rotations_from_6d(&gr6[static_cast<std::size_t>(t * J * 6)], want.data());
      for (int j = 0; j < J; ++j) {
        if (mod.is_end_site(j)) continue;
        const std::size_t k = static_cast<std::size_t>(j);
        e2e_r = std::max(e2e_r, double(1.0f - std::fabs(glm::dot(want[k], R[k]))));
      }
      // Root translation = the captured root (root_scale 1).
      CHECK(glm::length(root - P[static_cast<std::size_t>(mod.root())]) < 1e-4f);
    }
    CHECK(e2e_g <= 2 * tol);
    CHECK(e2e_r <= 1e-5);
    report += ", end-to-end g " + sci(e2e_g) + ", rotations 1-|dot| " + sci(e2e_r);
    const std::string kind = half ? "16-bit" : "fp32";
    MESSAGE(path << " (" << kind << " weights, tol " << sci(tol) << "): " << report);
  }
}

TEST_CASE("retarget: module pairing, batch == single, root scaling, no allocation per frame") {
  const std::vector<std::string> files = golden_files();
  REQUIRE_MESSAGE(!files.empty(), "expected the shipped models in models/ (or UPE_MODELS_DIR)");
  Golden g;
  REQUIRE(upe::read_file_bytes(files[0].c_str(), g.bytes).is_ok());
  REQUIRE(upe::WeightsFile::parse(g.bytes, g.file).is_ok());
  const std::string dir = dir_of(files[0]);
  const std::string core_path = dir + "/" + std::string(g.file.value("golden.core"));
  const std::string mod_path = dir + "/" + std::string(g.file.value("golden.module"));
  upe::CoreModel core;
  upe::TopologyModel mod;
  REQUIRE(upe::CoreModel::load_file(core_path.c_str(), core).is_ok());
  REQUIRE(upe::TopologyModel::load_file(mod_path.c_str(), core, mod).is_ok());
  // A module against another core: refused, naming both ids.
  {
    std::vector<uint8_t> bytes;
    REQUIRE(upe::read_file_bytes(mod_path.c_str(), bytes).is_ok());
    upe::WeightsFile f;
    REQUIRE(upe::WeightsFile::parse(bytes, f).is_ok());
    upe::CoreModel other;
    std::vector<uint8_t> cb;
    REQUIRE(upe::read_file_bytes(core_path.c_str(), cb).is_ok());
    // Flip one byte of core_id in MODL (first 8 bytes of the section) and fix the checksum.
    upe::WeightsFile cf;
    REQUIRE(upe::WeightsFile::parse(cb, cf).is_ok());
    const uint64_t id = cf.core_id();
    std::size_t at = 0;
    for (std::size_t i = 0; i + 8 <= cb.size(); ++i) {
      uint64_t v = 0;
      for (int k = 0; k < 8; ++k) v |= uint64_t(cb[i + static_cast<std::size_t>(k)]) << (8 * k);
      if (v == id) {
        at = i;
        break;
      }
    }
    REQUIRE(at > 0);
    cb[at] ^= 0x5A;
    const uint32_t crc = upe::detail::weights_checksum(cb);
    for (int k = 0; k < 4; ++k) cb[16 + static_cast<std::size_t>(k)] = uint8_t(crc >> (8 * k));
    REQUIRE(upe::WeightsFile::parse(cb, cf).is_ok());
    REQUIRE(upe::CoreModel::load(cf, other).is_ok());
    upe::TopologyModel m2;
    const upe::Status st = upe::TopologyModel::load(f, other, m2);
    CHECK(st.code() == upe::ErrorCode::incompatible_model);
    CHECK(std::string(st.message()).find("trained against core") != std::string::npos);
    // And a core file given as a module.
    CHECK(upe::TopologyModel::load(cf, other, m2).code() == upe::ErrorCode::incompatible_model);
    upe::RetargetContext bad;
    CHECK(upe::RetargetContext::create(other, &mod, &mod, 1, {}, bad).code() == upe::ErrorCode::incompatible_model);
  }
  // A clip of this module's skeleton: the golden world joints are not enough
  // for FK, so build poses from the IK of the golden joints through the module.
  const int J = mod.joint_count();
  const std::size_t Js = static_cast<std::size_t>(J);
  upe::RetargetOptions opt;
  opt.ik.max_iterations = 4;
  upe::RetargetContext single, batch;
  REQUIRE(upe::RetargetContext::create(core, &mod, &mod, 1, opt, single).is_ok());
  REQUIRE(upe::RetargetContext::create(core, &mod, &mod, 3, opt, batch).is_ok());
  // Source poses: rest + small random-ish rotations, three characters.
  std::vector<glm::quat> src(3 * Js);
  std::vector<glm::vec3> roots(3);
  for (std::size_t b = 0; b < 3; ++b) {
    for (std::size_t j = 0; j < Js; ++j)
      src[b * Js + j] =
          upe::quat_from_axis_angle(glm::normalize(glm::vec3(1.0f, float(j % 3), float(b))), 0.1f * float((j + b) % 5));
    roots[b] = glm::vec3(float(b), 0.9f, 0.5f * float(b));
  }
  std::vector<glm::quat> out_b(3 * Js), out_s(Js);
  std::vector<glm::vec3> root_b(3), root_s(1);
  REQUIRE(batch.retarget(src, roots, out_b, root_b, 3).is_ok());
  for (std::size_t b = 0; b < 3; ++b) {
    single.reset();
    REQUIRE(single
                .retarget(upe::Span<const glm::quat>(src.data() + b * Js, Js), upe::Span<const glm::vec3>(&roots[b], 1),
                          out_s, root_s, 1)
                .is_ok());
    float worst = 0.0f;
    for (std::size_t j = 0; j < Js; ++j)
      worst = std::max(worst, 1.0f - std::fabs(glm::dot(out_s[j], out_b[b * Js + j])));
    CHECK(worst < 1e-4f);
    CHECK(glm::length(root_s[0] - root_b[b]) < 1e-4f);
  }
  // Second frame: no allocation on the per-frame path.
  for (auto& r : roots) r += glm::vec3(0.02f, 0.0f, 0.05f);
  const long before = upe_test::allocation_count();
  const upe::Status st = batch.retarget(src, roots, out_b, root_b, 3);
  const long after = upe_test::allocation_count();
  CHECK(st.is_ok());
  CHECK(after == before);
  // Root scaling: a target context with root_scale 0.5 puts the root at half the height and half the xz.
  upe::RetargetOptions half = opt;
  half.root_scale = 0.5f;
  upe::RetargetContext hc;
  REQUIRE(upe::RetargetContext::create(core, &mod, &mod, 1, half, hc).is_ok());
  std::vector<glm::vec3> r1 = {glm::vec3(2.0f, 0.9f, 1.0f)};
  REQUIRE(hc.retarget(upe::Span<const glm::quat>(src.data(), Js), r1, out_s, root_s, 1).is_ok());
  CHECK(glm::length(root_s[0] - glm::vec3(1.0f, 0.45f, 0.5f)) < 1e-4f);
  r1[0] += glm::vec3(0.4f, 0.0f, -0.2f);
  REQUIRE(hc.retarget(upe::Span<const glm::quat>(src.data(), Js), r1, out_s, root_s, 1).is_ok());
  CHECK(glm::length(root_s[0] - glm::vec3(1.2f, 0.45f, 0.4f)) < 1e-4f);
  // Errors: wrong sizes, batch beyond the context, NaN input.
  CHECK(batch.retarget(src, roots, out_b, root_b, 4).code() == upe::ErrorCode::size_mismatch);
  src[1].x = std::nanf("");
  CHECK(!batch.retarget(src, roots, out_b, root_b, 3).is_ok());
}

TEST_CASE("retarget: the f32 core and module loaded as bf16 run exactly the shipped bf16 exports") {
  // models/core.upew + m21.upew (f32) re-encoded at load must equal
  // core_bf16.upew + m21_bf16.upew, which the exporter rounded in numpy: the
  // C++ and Python roundings agree bit for bit, so one f32 file can serve both.
  const upe::WeightLoadOptions as_bf16{true, upe::WeightStorage::bf16};
  upe::CoreModel core32, core16, core_conv;
  REQUIRE(upe::CoreModel::load_file(shipped("core.upew").c_str(), core32).is_ok());
  REQUIRE(upe::CoreModel::load_file(shipped("core_bf16.upew").c_str(), core16).is_ok());
  REQUIRE(upe::CoreModel::load_file(shipped("core.upew").c_str(), core_conv, as_bf16).is_ok());
  CHECK(core_conv.core_id() == core32.core_id());
  CHECK(core_conv.encoder().storage() == upe::WeightStorage::bf16);
  upe::TopologyModel m16, m_conv;
  REQUIRE(upe::TopologyModel::load_file(shipped("m21_bf16.upew").c_str(), core16, m16).is_ok());
  REQUIRE(upe::TopologyModel::load_file(shipped("m21.upew").c_str(), core_conv, m_conv, as_bf16).is_ok());
  Golden g;
  REQUIRE(upe::read_file_bytes(shipped("m21_golden.upew").c_str(), g.bytes).is_ok());
  REQUIRE(upe::WeightsFile::parse(g.bytes, g.file).is_ok());
  const int N = std::atoi(std::string(g.file.value("golden.frames")).c_str());
  REQUIRE(N > 0);
  const std::vector<float> anchor = g.get("golden.anchor"), joints = g.get("golden.joints");
  CHECK(run_net(core_conv.encoder(), anchor, N) == run_net(core16.encoder(), anchor, N));
  CHECK(run_net(m_conv.to_anchor(), joints, N) == run_net(m16.to_anchor(), joints, N));
  CHECK(run_net(m_conv.from_anchor(), anchor, N) == run_net(m16.from_anchor(), anchor, N));
  // And the conversion really happened: the f32 network differs from the bf16 one.
  CHECK(run_net(core32.encoder(), anchor, N) != run_net(core16.encoder(), anchor, N));
}

TEST_CASE("retarget: glTF character modules are marked bind-pose form, BVH modules are not") {
  const ShippedModules m("CesiumMan_bf16.upew", "m21_bf16.upew");
  const upe::TopologyModel &cesium = m.a, &m21 = m.b;
  CHECK(cesium.gltf_bind_form());
  CHECK(cesium.convention() == "CesiumMan");
  CHECK_FALSE(m21.gltf_bind_form());
}

TEST_CASE("retarget: ik.frame: the Robot's r gives rotations in the normalised frame; a bad value is refused") {
  const ShippedModules m("Quaternius_Robot_bf16.upew", "m21_bf16.upew");
  const upe::TopologyModel &robot = m.a, &m21 = m.b;
  CHECK(robot.ik_frame_global());
  CHECK_FALSE(m21.ik_frame_global());
  // The same file with ik.frame = "glob4l" (checksum recomputed): refused, the key named.
  std::vector<uint8_t> b;
  REQUIRE(upe::read_file_bytes(shipped("Quaternius_Robot_bf16.upew").c_str(), b).is_ok());
  const std::string text(b.begin(), b.end());
  const std::size_t key = text.find("ik.frame");
  REQUIRE(key != std::string::npos);
  const std::size_t at = text.find("global", key);
  REQUIRE(at != std::string::npos);
  b[at + 4] = '4';
  upe::weights_format::store_u32(b.data() + upe::weights_format::kOffChecksum, upe::detail::weights_checksum(b));
  upe::WeightsFile f;
  REQUIRE(upe::WeightsFile::parse(b, f).is_ok());
  upe::TopologyModel bad;
  const upe::Status st = upe::TopologyModel::load(f, m.core, bad);
  CHECK(st.code() == upe::ErrorCode::bad_section);
  CHECK(std::string(st.message()).find("ik.frame = 'glob4l'") != std::string::npos);
}
