// upe-retarget: retarget a BVH clip onto another skeleton (BVH or a rigged
// glTF character) and write BVH or an animated glTF.
//
//   upe-retarget SOURCE.bvh --to TARGET.(bvh|glb|gltf) -o OUT.(bvh|glb|gltf)
//                [--models DIR] [--core FILE] [--no-refine] [--no-contacts]
//                [--start F] [--frames N] [--step K]     clip: frames F, F+K, ... (N of them)
//                [--map anchor=joint]... [--map-file FILE]  name-mapping overrides (module-less targets)
//                [--sheet OUT.png] [--columns C]          contact sheet: source and target over C frames
//                [--storage f32|f16|bf16|bf16-dot]        re-encode every network's weights at load
//                [--verbose]                              conventions inferred, modules compared
//                [--up A] [--forward A] [--scale S]       the source's conventions (docs/CONVENTIONS.md)
//                [--target-up A] [--target-forward A] [--target-scale S]   the BVH target's
//                [--upe-space]                            BVH out in upe's metres / Y up, not the target file's own
//
// Modules: every topology module (*.upew, kind "topology") in --models
// (default models/) is loaded; the source and the target each pick the module
// whose skeleton matches theirs (upe/retarget/skeleton_match.hpp: the same
// tree, names naming the same joints, rest geometry equal up to constant joint
// frame rotations, which are converted; of two, the one stored like the core:
// models/ ships m21 both as f32 and bf16). The target's own rest offsets (its
// proportions) are used by the IK network and the refiner. A BVH output is
// written in the target file's own units and axes (--upe-space: upe's).
// A glTF target whose character module (the bind-pose form of
// MODULE_CONTRACT.md 3.1, models/<character>_bf16.upew) matches its skin by
// joint names and bind geometry (upe/retarget/gltf_module.hpp) is decoded
// through that module (g, r and the refiner on the module's SKEL, the
// character's bind proportions) and each frame converted to the skin's node
// rotations (and the translations of re-parented feet). A target without a
// module (any other rig) is decoded through the anchor: its joints are mapped to the
// anchor joints by name (joint_map.hpp's patterns plus --map / --map-file
// overrides), the pose decoder runs under the character's proportions and the
// gradient IK refiner solves the character's rotations and root translation
// (MappedTargetContext). A source without a module is encoded through the
// presets (MODULE_CONTRACT.md section 5, models/preset_*.upew): its joints are
// mapped by name (patterns only) and the preset that maps the most of them is
// used, its other joints filled in (PresetEncodeContext). glTF targets are written as a copy of the
// character with the clip as its only animation (.glb or .gltf).
// Prints the per-stage time per frame.
#include <dirent.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "contact_sheet.hpp"
#if UPE_WITH_GLTF
#include "gltf_character.hpp"
#endif
#include "upe/io/bvh.hpp"
#include "upe/io/bvh_writer.hpp"
#include "upe/retarget/gltf_module.hpp"
#include "upe/retarget/humanoid_map.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/mapped_target.hpp"
#include "upe/retarget/preset.hpp"
#include "upe/retarget/retarget.hpp"
#include "upe/retarget/skeleton_match.hpp"
#include "upe/retarget/sub_skeleton.hpp"

namespace {

bool ends_with(const std::string& s, const char* suffix) {
  const std::size_t n = std::strlen(suffix);
  if (s.size() < n) return false;
  for (std::size_t i = 0; i < n; ++i) {
    char a = s[s.size() - n + i];
    if (a >= 'A' && a <= 'Z') a = static_cast<char>(a - 'A' + 'a');
    if (a != suffix[i]) return false;
  }
  return true;
}

int fail(const std::string& what, const upe::Status& st) {
  std::fprintf(stderr, "upe-retarget: %s: %s (%s)\n", what.c_str(), st.message(), upe::error_code_name(st.code()));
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
  std::sort(out.begin(), out.end());
  return out;
}

std::string trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t' || s[a] == '\r')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r')) --b;
  return s.substr(a, b - a);
}

// "anchor=joint" -> pair; false on a malformed line.
bool parse_override(const std::string& line, std::pair<std::string, std::string>& out) {
  const std::size_t eq = line.find('=');
  if (eq == std::string::npos) return false;
  out = {trim(line.substr(0, eq)), trim(line.substr(eq + 1))};
  return !out.first.empty();
}

bool parse_axis(const std::string& s, upe::Axis& out) {
  static constexpr upe::Axis kAll[] = {upe::Axis::pos_x, upe::Axis::neg_x, upe::Axis::pos_y,
                                       upe::Axis::neg_y, upe::Axis::pos_z, upe::Axis::neg_z};
  for (const upe::Axis a : kAll)
    if (s == upe::axis_name(a)) {
      out = a;
      return true;
    }
  return false;
}

// What the reader inferred and from what (docs/CONVENTIONS.md), for --verbose.
void print_conventions(const char* role, const std::string& file, const upe::convention::Resolved& c) {
  std::printf("%s %s:\n", role, file.c_str());
  if (c.up_given)
    std::printf("  up %s (given)\n", upe::axis_name(c.source_up));
  else
    std::printf("  up %s: the upper body above the legs in %d of %d sampled frames\n", upe::axis_name(c.source_up),
                c.up_votes, c.votes);
  std::printf("  axes: file %s becomes +Z (%s)\n", upe::axis_name(c.source_forward),
              c.forward_given ? "given" : "the smallest rotation taking up to +Y; the file's horizontal axes are kept");
  std::printf("  facing at frame 0: %s (%s)\n", c.facing == upe::Axis::infer ? "unknown" : upe::axis_name(c.facing),
              c.facing_cue);
  std::printf("  unit %s, %.6g m per file unit (median height %.4g file units, standing %.4g, pelvis %.4g)\n",
              c.unit_name, c.scale, c.source_height, c.standing_height, c.pelvis_height);
}

#if UPE_WITH_GLTF

// write_gltf_animation writes rotations and joint 0's translation; a glTF
// module also moves joints whose translation changes (re-parented feet, a
// node rest that is not the bind pose): their channels are added to the
// written animation and the file is written again. Node translation = F.q^-1
// (t / parent scale - F.t) / F.s, the inverse of gltf_character.hpp's folding.
upe::Status add_translation_channels(upe_example::GltfCharacter& ch, const upe::GltfModuleMap& gm,
                                     const std::vector<glm::vec3>& translations, int frames, const std::string& path) {
  namespace g = upe_test::gltf;
  tinygltf::Model& m = ch.model;
  if (m.animations.size() != 1 || m.animations[0].samplers.empty())
    return upe::Status::error(upe::ErrorCode::invalid_argument, "no written animation to add translations to");
  const std::size_t J = ch.skin.joint_nodes.size(), F = static_cast<std::size_t>(frames);
  const std::vector<g::NodeLocal> rest = g::rest_locals(m);
  const std::vector<glm::dmat4> world = g::world_matrices(m, rest);
  tinygltf::Animation& anim = m.animations[0];
  const int input = anim.samplers[0].input;
  bool any = false;
  for (std::size_t j = 1; j < J; ++j) {
    if (!gm.translation_animated(static_cast<int>(j))) continue;
    g::Similarity folded;
    for (int f : ch.skin.folded_nodes[j]) {
      g::Similarity o;
      UPE_TRY(g::node_similarity(m, rest[static_cast<std::size_t>(f)], f, o));
      folded = g::compose(folded, o);
    }
    const int p = ch.skin.skeleton.parents[j];
    const float ps =
        p < 0 ? 1.0f
              : static_cast<float>(glm::length(
                    glm::dvec3(world[static_cast<std::size_t>(ch.skin.joint_nodes[static_cast<std::size_t>(p)])][0])));
    const glm::quat fq = glm::conjugate(folded.q);
    std::vector<float> t(F * 3);
    for (std::size_t f = 0; f < F; ++f) {
      const glm::vec3 v = fq * ((translations[f * J + j] / ps - folded.t) / folded.s);
      t[3 * f] = v.x;
      t[3 * f + 1] = v.y;
      t[3 * f + 2] = v.z;
    }
    tinygltf::AnimationSampler smp;
    smp.input = input;
    smp.output = upe_example::detail::add_accessor(m, t, TINYGLTF_TYPE_VEC3, F);
    smp.interpolation = "LINEAR";
    anim.samplers.push_back(smp);
    tinygltf::AnimationChannel c;
    c.sampler = static_cast<int>(anim.samplers.size()) - 1;
    c.target_node = ch.skin.joint_nodes[j];
    c.target_path = "translation";
    anim.channels.push_back(c);
    any = true;
  }
  if (!any) return upe::Status::ok();
  tinygltf::TinyGLTF writer;
  const bool binary = upe_example::has_suffix_ci(path, ".glb");
  if (!writer.WriteGltfSceneToFile(&m, path, true, true, !binary, binary))
    return upe::Status::error(upe::ErrorCode::io_error, "tinygltf could not write %s", path.c_str());
  return upe::Status::ok();
}
#endif

// The joints of a skeleton without a module, mapped to the anchor by
// structure, geometry and names (humanoid_map.hpp) in a standing pose: the
// clip's first frame, else the rest pose. Overrides win. Where the structure
// cannot be read but the names can (joint_map.hpp), the names decide; `how`
// says which.
upe::Status map_body(const upe::Skeleton& s, const upe::Motion* clip, const std::vector<upe::JointNameOverride>& ov,
                     upe::JointMap& map, std::string& how) {
  const std::size_t n = s.parents.size();
  const bool animated = clip != nullptr && clip->frame_count > 0 && clip->joint_count == static_cast<int>(n);
  std::vector<glm::vec3> world(n);
  const glm::vec3 root = animated ? clip->root_translations[0] : (n > 0 ? s.rest_translations[0] : glm::vec3(0.0f));
  upe::FkJob fk{&s,
                1,
                animated ? clip->frame_rotations(0) : upe::Span<const glm::quat>(s.rest_rotations),
                {&root, 1},
                animated && !clip->local_translations.empty()
                    ? upe::Span<const glm::vec3>(clip->local_translations.data(), n)
                    : upe::Span<const glm::vec3>(),
                world,
                {}};
  UPE_TRY(fk.run());
  const upe::Status st = upe::map_humanoid(s, world, ov, map);
  if (st) {
    how = "mapped by structure";
    return st;
  }
  if (upe::map_joints_by_name(s, ov, map)) {
    how = std::string("mapped by name (") + st.message() + ")";
    return upe::Status::ok();
  }
  return st;
}

struct StageSum {
  upe::RetargetTiming t;
  void add(const upe::RetargetTiming& x) { t += x; }
};

}  // namespace

int main(int argc, char** argv) {
  std::string source, target, out, models = "models", core_path, sheet, map_file;
  std::vector<std::pair<std::string, std::string>> overrides;
  bool refine = true, contacts = true, verbose = false, upe_space = false;
  upe::BvhOptions src_opt, tgt_opt;  // --up/--forward/--scale, --target-up/...
  int max_frames = -1, start = 0, step = 1, columns = 6;
  upe::WeightLoadOptions load;  // --storage
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : std::string(); };
    if (a == "--to") {
      target = next();
    } else if (a == "-o") {
      out = next();
    } else if (a == "--models") {
      models = next();
    } else if (a == "--core") {
      core_path = next();
    } else if (a == "--no-refine") {
      refine = false;
    } else if (a == "--no-contacts") {
      contacts = false;
    } else if (a == "--verbose" || a == "-v") {
      verbose = true;
    } else if (a == "--upe-space") {
      upe_space = true;
    } else if (a == "--up" || a == "--forward" || a == "--target-up" || a == "--target-forward") {
      upe::BvhOptions& o = a.rfind("--target", 0) == 0 ? tgt_opt : src_opt;
      const std::string v = next();
      if (!parse_axis(v, a.find("up") != std::string::npos ? o.up : o.forward)) {
        std::fprintf(stderr, "upe-retarget: %s takes +X, -X, +Y, -Y, +Z or -Z, not '%s'\n", a.c_str(), v.c_str());
        return 2;
      }
    } else if (a == "--scale" || a == "--target-scale") {
      const float v = std::strtof(next().c_str(), nullptr);
      if (!(v > 0.0f)) {
        std::fprintf(stderr, "upe-retarget: %s takes metres per file unit (> 0)\n", a.c_str());
        return 2;
      }
      (a == "--scale" ? src_opt : tgt_opt).scale = v;
    } else if (a == "--frames") {
      max_frames = std::atoi(next().c_str());
    } else if (a == "--start") {
      start = std::atoi(next().c_str());
    } else if (a == "--step") {
      step = std::max(1, std::atoi(next().c_str()));
    } else if (a == "--sheet") {
      sheet = next();
    } else if (a == "--columns") {
      columns = std::max(1, std::atoi(next().c_str()));
    } else if (a == "--map-file") {
      map_file = next();
    } else if (a == "--storage") {
      const std::string v = next();
      load.convert = true;
      if (!upe::storage_from_name(v, load.storage)) {
        std::fprintf(stderr, "upe-retarget: --storage takes f32, f16, bf16 or bf16-dot, not '%s'\n", v.c_str());
        return 2;
      }
    } else if (a == "--map") {
      std::pair<std::string, std::string> o;
      if (!parse_override(next(), o)) {
        std::fprintf(stderr, "upe-retarget: --map takes anchor_joint=skeleton_joint\n");
        return 2;
      }
      overrides.push_back(o);
    } else if (source.empty() && a[0] != '-') {
      source = a;
    } else {
      std::fprintf(stderr, "upe-retarget: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  if (source.empty() || target.empty() || out.empty()) {
    std::fprintf(stderr,
                 "usage: upe-retarget SOURCE.bvh --to TARGET.(bvh|glb|gltf) -o OUT.(bvh|glb|gltf) [--models DIR]\n"
                 "       [--core FILE] [--no-refine] [--no-contacts] [--start F] [--frames N] [--step K] [--map "
                 "anchor=joint]...\n"
                 "       [--map-file FILE] [--sheet OUT.png] [--columns C] [--storage f32|f16|bf16|bf16-dot]\n"
                 "       [--verbose] [--up A] [--forward A] [--scale S] [--target-up A] [--target-forward A]\n"
                 "       [--target-scale S] [--upe-space]\n");
    return 2;
  }
  if (!map_file.empty()) {
    std::ifstream in(map_file);
    if (!in) return fail(map_file, upe::Status::error(upe::ErrorCode::io_error, "cannot open the map file"));
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      ++n;
      line = trim(line.substr(0, line.find('#')));
      if (line.empty()) continue;
      std::pair<std::string, std::string> o;
      if (!parse_override(line, o))
        return fail(map_file, upe::Status::error(upe::ErrorCode::parse_error,
                                                 "line %d: expected anchor_joint = skeleton_joint", n));
      overrides.push_back(o);
    }
  }
  const bool gltf_target = ends_with(target, ".glb") || ends_with(target, ".gltf");
  const bool gltf_out = ends_with(out, ".glb") || ends_with(out, ".gltf");
#if !UPE_WITH_GLTF
  if (gltf_target || gltf_out) {
    std::fprintf(stderr, "upe-retarget: built without tinygltf: glTF targets and outputs are not available\n");
    return 2;
  }
#endif
  if (gltf_out != gltf_target) {
    std::fprintf(stderr, "upe-retarget: a %s target is written as %s (-o %s)\n", gltf_target ? "glTF" : "BVH",
                 gltf_target ? ".glb or .gltf" : ".bvh", out.c_str());
    return 2;
  }
  // Models.
  if (core_path.empty()) {
    // The bf16 core when shipped (the modules are bf16 and were exported against it; same core_id).
    core_path = models + "/core_bf16.upew";
    if (std::FILE* f = std::fopen(core_path.c_str(), "rb"))
      std::fclose(f);
    else
      core_path = models + "/core.upew";
  }
  upe::CoreModel core;
  if (auto st = upe::CoreModel::load_file(core_path.c_str(), core, load); !st) return fail(core_path, st);
  std::vector<std::unique_ptr<upe::TopologyModel>> modules;
  std::vector<upe::GltfBindForm> bind_forms;  // per module: gltf.nodes / bind rotations of a bind-form module
  std::vector<std::unique_ptr<upe::PresetModel>> presets;
  for (const std::string& f : upew_files(models)) {
    std::vector<uint8_t> bytes;
    upe::WeightsFile wf;
    if (!upe::read_file_bytes(f.c_str(), bytes) || !upe::WeightsFile::parse(bytes, wf)) continue;
    if (wf.module_kind() == "preset" && wf.core_id() == core.core_id()) {
      auto p = std::make_unique<upe::PresetModel>();
      if (auto st = upe::PresetModel::load(wf, core, *p, load); !st) return fail(f, st);
      presets.push_back(std::move(p));
      continue;
    }
    if (wf.module_kind() != "topology") continue;
    auto m = std::make_unique<upe::TopologyModel>();
    if (auto st = upe::TopologyModel::load(wf, core, *m, load); !st) return fail(f, st);
    upe::GltfBindForm bf;
    if (m->gltf_bind_form())
      if (auto st = upe::GltfBindForm::read(wf, m->joint_count(), bf); !st) return fail(f, st);
    bind_forms.push_back(std::move(bf));
    modules.push_back(std::move(m));
  }
  // A module is used for a skeleton only when the tree, the joints its names
  // name and the rest geometry agree (skeleton_match.hpp); frames that differ
  // by constant rotations are converted. glTF character modules (bind-pose
  // form, MODULE_CONTRACT.md 3.1) are not picked here: they are matched to a
  // glTF target's skin by its bind pose (gltf_module.hpp, below).
  auto pick = [&](const upe::Skeleton& s, const char* role, upe::SkeletonMatch& match) -> const upe::TopologyModel* {
    const upe::TopologyModel* found = nullptr;
    for (const auto& m : modules) {
      upe::SkeletonMatch sm;
      if (auto st = upe::match_skeleton(m->skeleton(), s, sm); !st) {
        if (verbose) std::printf("%s: module %s not compared: %s\n", role, m->name().c_str(), st.message());
        continue;
      }
      if (!sm.matches) {
        if (verbose && sm.why.rfind("the joint tree differs", 0) != 0)
          std::printf("%s: module %s not used: %s\n", role, m->name().c_str(), sm.why.c_str());
        continue;
      }
      if (m->gltf_bind_form()) {
        if (verbose)
          std::printf("%s: module %s is a glTF bind-pose module: used only for its glTF character's skin\n", role,
                      m->name().c_str());
        continue;
      }
      if (verbose)
        std::printf("%s: module %s matches (%s names; rest shapes within %.1f degrees, frames turned up to %.1f)\n",
                    role, m->name().c_str(), sm.same_names ? "same" : "other",
                    static_cast<double>(sm.worst_residual_deg), static_cast<double>(sm.largest_turn_deg));
      // Prefer equal names, then the closest rest geometry, then frames that
      // need the least turning, then weights stored like the core's.
      const auto rank = [](const upe::SkeletonMatch& x) {
        return std::make_tuple(x.same_names ? 0 : 1, std::round(x.worst_residual_deg), std::round(x.largest_turn_deg));
      };
      const bool better = found == nullptr || rank(sm) < rank(match) ||
                          (rank(sm) == rank(match) && m->to_anchor().storage() == core.encoder().storage());
      if (better) {
        found = m.get();
        match = sm;
      }
    }
    if (found != nullptr && (verbose || match.frames_differ || !match.same_names))
      std::printf("%s: module %s (%s; %s)\n", role, found->name().c_str(),
                  match.same_names ? "same joint names" : "other names for the same joints",
                  match.frames_differ ? "joint frames differ by constant rotations, converted" : "same joint frames");
    return found;
  };
  // No module for the skeleton itself: one whose skeleton it holds with
  // joints added (split bones, twist bones, helpers) or taken away (fingers, a
  // spine joint), by exact names (sub_skeleton.hpp); the most shared joints, then the
  // fewest missing, win.
  auto pick_sub = [&](const upe::Skeleton& s, const char* role, upe::SubSkeleton& sub,
                      upe::SkeletonMatch& match) -> const upe::TopologyModel* {
    const upe::TopologyModel* found = nullptr;
    for (const auto& m : modules) {
      if (m->gltf_bind_form()) continue;
      upe::SubSkeleton cand;
      upe::SkeletonMatch cm;
      if (!upe::find_sub_skeleton(m->skeleton(), s, cand) || !cand.usable) {
        if (verbose && cand.shared > 0)
          std::printf("%s: module %s not used as a sub-skeleton: %s\n", role, m->name().c_str(), cand.why.c_str());
        continue;
      }
      if (!upe::match_skeleton(m->skeleton(), cand.module_shaped, cm) || !cm.matches) {
        if (verbose)
          std::printf("%s: module %s not used as a sub-skeleton: %s\n", role, m->name().c_str(), cm.why.c_str());
        continue;
      }
      if (found == nullptr || cand.shared > sub.shared ||
          (cand.shared == sub.shared &&
           (cand.missing < sub.missing ||
            (cand.missing == sub.missing && m->to_anchor().storage() == core.encoder().storage())))) {
        found = m.get();
        sub = std::move(cand);
        match = cm;
      }
    }
    if (found != nullptr)
      std::printf(
          "%s: module %s through its skeleton inside this one (%d joints shared, %d of the module's missing, %d "
          "extra)\n",
          role, found->name().c_str(), sub.shared, sub.missing, sub.extra);
    return found;
  };
  // Source clip.
  upe::Skeleton src_skel;
  upe::Motion full;
  upe::convention::Resolved src_conv;
  if (auto st = upe::read_bvh_file(source, src_opt, src_skel, full, nullptr, &src_conv); !st) return fail(source, st);
  if (verbose) print_conventions("source", source, src_conv);
  upe::SkeletonMatch src_match;
  const upe::TopologyModel* sm = pick(src_skel, "source", src_match);
  upe::SubSkeleton src_sub;
  if (sm == nullptr) sm = pick_sub(src_skel, "source", src_sub, src_match);
  if (src_sub.usable) {  // the clip on the module's tree: the same world motion of the shared joints
    const std::size_t nm = src_sub.module_shaped.parents.size();
    upe::Motion shaped;
    shaped.frame_count = full.frame_count;
    shaped.joint_count = static_cast<int>(nm);
    shaped.frame_time = full.frame_time;
    shaped.root_translations = full.root_translations;
    shaped.local_rotations.resize(nm * static_cast<std::size_t>(full.frame_count));
    std::vector<glm::quat> scratch(src_sub.scratch_size());
    for (int f = 0; f < full.frame_count; ++f)
      if (auto st = upe::to_module_shape(
              src_sub, src_skel, full.frame_rotations(f),
              upe::Span<glm::quat>(shaped.local_rotations.data() + static_cast<std::size_t>(f) * nm, nm), scratch);
          !st)
        return fail("source sub-skeleton", st);
    full = std::move(shaped);
    src_skel = src_sub.module_shaped;
  }
  // A matched source whose joint frames differ is read in the module's frames
  // (same world motion): its rest pose is then the module's standing figure.
  if (sm != nullptr && src_match.frames_differ) {
    for (int f = 0; f < full.frame_count; ++f) {
      upe::Span<glm::quat> r(full.local_rotations.data() + static_cast<std::size_t>(f) * src_skel.parents.size(),
                             src_skel.parents.size());
      if (auto st = upe::to_module_frames(src_match, src_skel.parents, r); !st) return fail("source frames", st);
    }
    src_skel = upe::in_module_frames(src_match, src_skel);
  }
  // No module: the preset with the most joints that the source's names cover.
  const upe::PresetModel* sp = nullptr;
  upe::JointMap src_map;
  if (sm == nullptr) {
    std::string how;
    if (auto ms = map_body(src_skel, &full, {}, src_map, how); !ms)
      return fail(source + " (no module for this skeleton; mapping it to a preset)", ms);
    if (verbose) std::printf("source: no module; %d joints %s\n", src_map.mapped_count(), how.c_str());
    // The preset that maps the most of the source's joints (its other joints are filled in), the smaller on a tie.
    for (const auto& p : presets)
      if (sp == nullptr || p->mapped(src_map) > sp->mapped(src_map) ||
          (p->mapped(src_map) == sp->mapped(src_map) && p->anchor_joints().size() < sp->anchor_joints().size()))
        sp = p.get();
    if (sp == nullptr) {
      std::fprintf(stderr,
                   "upe-retarget: no module in %s for the source skeleton (%d joints, root '%s') and no preset "
                   "(preset_*.upew, %zu loaded)\n",
                   models.c_str(), src_skel.joint_count(), src_skel.names[0].c_str(), presets.size());
      return 1;
    }
  }
  const std::string source_kind = sm != nullptr ? sm->name() : "preset " + sp->name();
  const std::size_t js = static_cast<std::size_t>(src_skel.joint_count());
  upe::Motion clip;
  clip.joint_count = full.joint_count;
  clip.frame_time = full.frame_time * step;
  for (int f = std::max(0, start); f < full.frame_count && (max_frames <= 0 || clip.frame_count < max_frames);
       f += step) {
    const upe::Span<const glm::quat> r = full.frame_rotations(f);
    clip.local_rotations.insert(clip.local_rotations.end(), r.begin(), r.end());
    clip.root_translations.push_back(full.root_translations[static_cast<std::size_t>(f)]);
    ++clip.frame_count;
  }
  if (clip.frame_count < 1) {
    std::fprintf(stderr, "upe-retarget: no frames selected (the clip has %d)\n", full.frame_count);
    return 1;
  }
  const int frames = clip.frame_count;
  // Target.
#if UPE_WITH_GLTF
  upe_example::GltfCharacter character;
#endif
  upe::Skeleton tgt_skel;
  if (gltf_target) {
#if UPE_WITH_GLTF
    if (auto st = upe_example::load_gltf_character(target, character); !st) return fail(target, st);
    tgt_skel = character.skin.skeleton;
#endif
  }
  upe::convention::Resolved tgt_conv;
  upe::Motion tgt_rest;
  if (!gltf_target) {
    if (auto st = upe::read_bvh_file(target, tgt_opt, tgt_skel, tgt_rest, nullptr, &tgt_conv); !st)
      return fail(target, st);
    if (verbose) print_conventions("target", target, tgt_conv);
  }
  upe::SkeletonMatch tgt_match;
  const upe::TopologyModel* tm = nullptr;
  // A glTF character whose own module (bind-pose form) matches its skin by
  // joint names and bind geometry is decoded through that module.
  upe::GltfModuleMap gltf_module;
  upe::GltfModuleScratch gltf_scratch;
#if UPE_WITH_GLTF
  if (gltf_target) {
    std::vector<glm::vec3> bind_pos;
    std::vector<glm::quat> bind_rot;
    if (auto st =
            upe_test::gltf::skin_bind_pose(character.model, character.skin_index, character.skin, bind_pos, bind_rot);
        !st)
      return fail(target + " (bind pose)", st);
    for (std::size_t i = 0; i < modules.size() && tm == nullptr; ++i) {
      if (!modules[i]->gltf_bind_form()) continue;
      upe::GltfModuleMatch gm;
      if (auto st = upe::GltfModuleMap::create(*modules[i], bind_forms[i], tgt_skel, {bind_pos, bind_rot}, {},
                                               gltf_module, gm);
          !st)
        return fail(modules[i]->name() + " (glTF module)", st);
      if (!gm.matches) {
        if (verbose) std::printf("target: module %s not used: %s\n", modules[i]->name().c_str(), gm.why.c_str());
        continue;
      }
      tm = modules[i].get();
      if (auto st = gltf_module.create_scratch(gltf_scratch); !st) return fail("glTF module", st);
      std::printf("target: module %s (glTF bind-pose form)\n", tm->name().c_str());
      if (verbose)
        std::printf(
            "  %d skin joints driven, %d helpers kept at rest, %d re-parented, %d synthesised tips, %d translations "
            "animated; bind positions within %.3g mm, rotations within %.3g degrees\n",
            gm.mapped, gm.helpers, gm.reparented, gm.tips, gm.translated,
            static_cast<double>(gm.worst_position * gm.height * 1000.0f), static_cast<double>(gm.worst_rotation_deg));
    }
  }
#endif
  const bool via_gltf_module = tm != nullptr;
  if (tm == nullptr) tm = pick(tgt_skel, "target", tgt_match);
  upe::SubSkeleton tgt_sub;
  if (tm == nullptr) tm = pick_sub(tgt_skel, "target", tgt_sub, tgt_match);
  // The decoder runs on the module's tree (the module-shaped skeleton of a
  // sub-skeleton match) in the module's joint frames (the target's
  // proportions, the module's bone axes); rotations are converted back per frame.
  const upe::Skeleton& tgt_tree = tgt_sub.usable ? tgt_sub.module_shaped : tgt_skel;
  // A glTF module decodes on its own SKEL (the character's bind pose and proportions).
  const upe::Skeleton tgt_in_module =
      via_gltf_module
          ? tm->skeleton()
          : (tm != nullptr && tgt_match.frames_differ ? upe::in_module_frames(tgt_match, tgt_tree) : tgt_tree);
  std::vector<glm::quat> dec_rot(via_gltf_module ? static_cast<std::size_t>(tm->joint_count())
                                                 : tgt_tree.parents.size()),
      sub_scratch(tgt_sub.scratch_size());
  // A target missing joints inside the module's tree cannot bend where the
  // module bends: its shared joints are refined onto the module-shaped pose.
  upe::IkRefiner file_ik;
  upe::IkContext file_ik_ctx;
  std::vector<glm::vec3> shaped_pos(tgt_tree.parents.size()), file_targets(tgt_skel.parents.size());
  const bool refine_on_file = tgt_sub.usable && tgt_sub.missing_inside > 0;
  if (refine_on_file) {
    std::vector<float> w(tgt_skel.parents.size(), 0.0f);
    for (std::size_t i = 0; i < w.size(); ++i) w[i] = tgt_sub.file_to_module[i] >= 0 ? 1.0f : 0.0f;
    upe::IkSettings ks;
    ks.max_iterations = 16;
    if (auto st = upe::IkRefiner::create(tgt_skel, ks, w, {}, file_ik); !st) return fail("target refiner", st);
    if (auto st = upe::IkContext::create(file_ik, file_ik_ctx); !st) return fail("target refiner", st);
  }
  const std::size_t jt = static_cast<std::size_t>(tgt_skel.joint_count());
  upe::Motion result;
  result.frame_count = frames;
  result.joint_count = tgt_skel.joint_count();
  result.frame_time = clip.frame_time;
  result.local_rotations.resize(static_cast<std::size_t>(frames) * jt);
  result.root_translations.resize(static_cast<std::size_t>(frames));
  // A glTF module's per-frame skin local translations (re-parented feet move in their glTF parent's frame).
  std::vector<glm::vec3> gltf_translations(via_gltf_module ? static_cast<std::size_t>(frames) * jt : 0);
  StageSum sum;
  double worst_ik = 0.0, mean_ik = 0.0;
  float root_scale = 1.0f;
  std::string target_kind;
  upe::JointMap map;
  // Encoder: the source's module, else its preset.
  upe::RetargetOptions eopt;
  eopt.measure_timing = true;
  eopt.frame_time = clip.frame_time;
  eopt.foot_contacts = contacts;
  upe::RetargetContext enc;
  upe::PresetEncodeContext penc;
  float src_root_height = 0.0f;
  if (sm != nullptr) {
    if (auto st = upe::RetargetContext::create(core, sm, nullptr, 1, eopt, enc, &src_skel); !st)
      return fail("encode context", st);
    src_root_height = enc.source_root_height();
  } else {
    if (auto st = upe::PresetEncodeContext::create(core, *sp, src_skel, src_map, 1, penc, true); !st)
      return fail("preset encode context", st);
    src_root_height = penc.source_root_height();
  }
  // Decoder: the target's module, else the anchor + refiner on its joints mapped by name.
  upe::RetargetContext dec;
  upe::MappedTargetContext mdec;
  if (tm != nullptr) {
    target_kind = "module " + tm->name() + (via_gltf_module ? " (glTF bind-pose form)" : "");
    upe::RetargetOptions opt = eopt;
    opt.refine = refine;
    if (auto st = upe::RetargetContext::create(core, nullptr, tm, 1, opt, dec, nullptr, &tgt_in_module); !st)
      return fail("decode context", st);
    if (src_root_height > 0.0f)
      if (auto st = dec.set_root_scale(dec.target_root_height() / src_root_height); !st) return fail("root scale", st);
    root_scale = dec.root_scale();
  } else {
    std::vector<upe::JointNameOverride> ov;
    for (const auto& o : overrides) ov.push_back({o.first, o.second});
    std::string how;
    if (auto st = map_body(tgt_skel, gltf_target ? nullptr : &tgt_rest, ov, map, how); !st)
      return fail(target + " (no module for this skeleton; mapping its joints to the anchor)", st);
    target_kind = "no module: anchor + refiner, " + std::to_string(map.mapped_count()) + " joints " + how;
    upe::MappedTargetOptions mopt;
    mopt.measure_timing = true;
    mopt.foot_contacts = contacts;
    if (auto st = upe::MappedTargetContext::create(core, tgt_skel, map, 1, mopt, mdec, src_root_height); !st)
      return fail("target context", st);
    root_scale = mdec.root_scale();
  }
  std::vector<float> latent(static_cast<std::size_t>(core.latent_size()));
  for (int f = 0; f < frames; ++f) {
    const glm::vec3 root = clip.root_translations[static_cast<std::size_t>(f)];
    upe::RootMotion m;
    upe::RootFrame fr;
    const upe::Span<const glm::vec3> root_span(&root, 1);
    if (auto st = sm != nullptr ? enc.encode(clip.frame_rotations(f), root_span, latent,
                                             upe::Span<upe::RootMotion>(&m, 1), 1, upe::Span<upe::RootFrame>(&fr, 1))
                                : penc.encode(clip.frame_rotations(f), root_span, latent,
                                              upe::Span<upe::RootMotion>(&m, 1), 1, upe::Span<upe::RootFrame>(&fr, 1));
        !st)
      return fail("encode", st);
    sum.add(sm != nullptr ? enc.timing() : penc.timing());
    upe::Span<glm::quat> rot(result.local_rotations.data() + static_cast<std::size_t>(f) * jt, jt);
    const upe::Span<glm::quat> dec_out = tgt_sub.usable || via_gltf_module ? upe::Span<glm::quat>(dec_rot) : rot;
    upe::Span<glm::vec3> root_out(&result.root_translations[static_cast<std::size_t>(f)], 1);
    const upe::Span<const upe::RootMotion> mspan(&m, 1);
    const upe::Span<const upe::RootFrame> fspan(&fr, 1);
    if (auto st = tm != nullptr ? dec.decode(latent, mspan, dec_out, root_out, 1, fspan)
                                : mdec.decode(latent, mspan, rot, root_out, 1, fspan);
        !st)
      return fail("decode", st);
    if (via_gltf_module)
      if (auto st =
              gltf_module.to_skin(dec_rot, root_out[0], rot,
                                  upe::Span<glm::vec3>(gltf_translations.data() + static_cast<std::size_t>(f) * jt, jt),
                                  root_out[0], gltf_scratch);
          !st)
        return fail("glTF module to skin", st);
    if (tm != nullptr && tgt_match.frames_differ)
      if (auto st = upe::to_file_frames(tgt_match, tgt_tree.parents, dec_out); !st) return fail("target frames", st);
    if (tgt_sub.usable)
      if (auto st = upe::to_file_shape(tgt_sub, tgt_skel, dec_rot, rot, sub_scratch); !st)
        return fail("target sub-skeleton", st);
    if (refine_on_file) {
      upe::FkJob fk{&tgt_tree, 1, dec_rot, root_out, {}, shaped_pos, {}};
      if (auto st = fk.run(); !st) return fail("target sub-skeleton FK", st);
      for (std::size_t i = 0; i < file_targets.size(); ++i) {
        const int j = tgt_sub.file_to_module[i];
        file_targets[i] = j >= 0 ? shaped_pos[static_cast<std::size_t>(j)] : glm::vec3(0.0f);
      }
      if (auto st = file_ik.run(file_ik_ctx, file_targets, rot, root_out[0]); !st) return fail("target refiner", st);
    }
    sum.add(tm != nullptr ? dec.timing() : mdec.timing());
    const upe::IkResult& r = tm != nullptr ? dec.ik_result(0) : mdec.ik_result(0);
    if (refine || tm == nullptr) {
      worst_ik = std::max(worst_ik, double(r.max_error));
      mean_ik += double(r.rms_error);
    }
  }
  // Outputs.
  if (gltf_target) {
#if UPE_WITH_GLTF
    if (auto st = upe_example::write_gltf_animation(character, result, out, "upe_retarget"); !st) return fail(out, st);
    if (via_gltf_module)
      if (auto st = add_translation_channels(character, gltf_module, gltf_translations, frames, out); !st)
        return fail(out, st);
#endif
  } else if (upe_space) {
    if (auto st = upe::write_bvh_file(out, tgt_skel, result); !st) return fail(out, st);
  } else {
    // In the target file's own units and axes, so the result drops in where
    // the target came from: offsets, root track and rotations mapped back.
    upe::Skeleton file_skel;
    upe::Motion file_rest;
    upe::BvhOptions raw;
    raw.up = upe::Axis::pos_y;
    raw.forward = upe::Axis::pos_z;
    raw.scale = 1.0f;
    if (auto st = upe::read_bvh_file(target, raw, file_skel, file_rest); !st) return fail(target, st);
    const glm::quat qi = glm::conjugate(glm::quat(tgt_conv.qm));
    const glm::mat3 mi = glm::transpose(glm::mat3(tgt_conv.m));
    const float inv = static_cast<float>(1.0 / tgt_conv.scale);
    upe::Motion in_file = result;
    for (glm::quat& q : in_file.local_rotations) q = glm::normalize(qi * q * glm::conjugate(qi));
    for (glm::vec3& t : in_file.root_translations) t = inv * (mi * t);
    upe::BvhWriteOptions wopt;
    wopt.units_per_metre = 1.0;  // the values are file units already
    wopt.precision = 9;
    if (auto st = upe::write_bvh_file(out, file_skel, in_file, wopt); !st) return fail(out, st);
  }
  const double k = 1.0 / frames;
  const upe::RetargetTiming& t = sum.t;
  std::printf("%s (%s, %d joints) -> %s (%s, %d joints): %d frames, root scale %.3f\n", source.c_str(),
              source_kind.c_str(), src_skel.joint_count(), target.c_str(), target_kind.c_str(), tgt_skel.joint_count(),
              frames, double(root_scale));
  std::printf("per frame, microseconds (%s MLP kernels, one core):\n", upe::Mlp::backend_name());
  std::printf(
      "  fk+normalise %8.1f\n  f            %8.1f\n  encoder      %8.1f\n  pose_decoder %8.1f\n"
      "  g            %8.1f\n  ik network   %8.1f\n  refiner      %8.1f\n  root motion  %8.1f\n"
      "  total        %8.1f\n",
      t.fk_normalise * k, t.f * k, t.encoder * k, t.pose_decoder * k, t.g * k, t.ik_net * k, t.refine * k, t.root * k,
      t.total() * k);
  if (tm == nullptr)
    std::printf("  (no module: g and the IK network are not used; the refiner solves from the decoded anchor)\n");
  if (refine || tm == nullptr)
    std::printf("refiner: joints off their targets, RMS %.3f cm mean, worst joint %.3f cm\n", 100.0 * mean_ik * k,
                worst_ik * 100.0);
  std::printf("wrote %s\n", out.c_str());
  if (!sheet.empty()) {
    std::vector<upe_example::SheetRow> rows(2);
    rows[0].label = "SOURCE " + source_kind + " (" + std::to_string(src_skel.joint_count()) + " JOINTS)";
    rows[0].skeleton = &src_skel;
    rows[0].world.resize(js * static_cast<std::size_t>(frames));
    rows[0].frame_time = clip.frame_time;
    upe::FkJob fs{&src_skel, frames, clip.local_rotations, clip.root_translations, {}, rows[0].world, {}};
    if (auto st = fs.run(); !st) return fail("source FK", st);
    std::string tname = target.substr(target.find_last_of('/') + 1);
    rows[1].label = "TARGET " + tname + " (" + (tm != nullptr ? tm->name() : std::string("MAPPED BY NAME")) + ", " +
                    std::to_string(tgt_skel.joint_count()) + " JOINTS)";
    rows[1].skeleton = &tgt_skel;
    rows[1].world.resize(jt * static_cast<std::size_t>(frames));
    rows[1].frame_time = clip.frame_time;
    upe::FkJob ft{&tgt_skel,     frames, result.local_rotations, result.root_translations, gltf_translations,
                  rows[1].world, {}};
    if (auto st = ft.run(); !st) return fail("target FK", st);
    const std::string title = "UPE RETARGET  " + source.substr(source.find_last_of('/') + 1) + " -> " + tname;
    if (auto st = upe_example::write_contact_sheet(sheet, rows, frames, columns, title); !st) return fail(sheet, st);
    std::printf("wrote %s\n", sheet.c_str());
  }
  return 0;
}
