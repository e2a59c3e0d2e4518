// upe-inspect: what upe reads from a motion file, as one JSON object.
//
//   upe-inspect FILE.bvh [--up AXIS] [--forward AXIS] [--scale S]
//   upe-inspect FILE.asf FILE.amc [...]
//
// Prints the conventions inferred from the animation (docs/CONVENTIONS.md):
// up, the axis change, facing, unit, height, the pelvis, the sampled frames
// and their world joints (metres, upe's convention, End Sites included).
// training/upe_train/inspect.py prints the same schema; the reader parity
// test compares the two. On an error: {"file": ..., "error": ...}, exit 1.
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/asf_amc.hpp"
#include "upe/io/bvh.hpp"
#include "upe/motion.hpp"

namespace {

void print_json_string(const std::string& s) {
  std::putchar('"');
  for (const char c : s) {
    if (c == '"' || c == '\\')
      std::printf("\\%c", c);
    else if (static_cast<unsigned char>(c) < 0x20)
      std::printf("\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
    else
      std::putchar(c);
  }
  std::putchar('"');
}

bool parse_axis(const char* s, upe::Axis& out) {
  static constexpr upe::Axis kAll[] = {upe::Axis::pos_x, upe::Axis::neg_x, upe::Axis::pos_y,
                                       upe::Axis::neg_y, upe::Axis::pos_z, upe::Axis::neg_z};
  for (const upe::Axis a : kAll)
    if (std::strcmp(s, upe::axis_name(a)) == 0) {
      out = a;
      return true;
    }
  return false;
}

bool ends_with(const std::string& s, const char* suffix) {
  const std::size_t n = std::strlen(suffix);
  return s.size() >= n && s.compare(s.size() - n, n, suffix) == 0;
}

int fail(const std::string& file, const upe::Status& st) {
  std::printf("{\"file\": ");
  print_json_string(file);
  std::printf(", \"error\": ");
  print_json_string(st.message());
  std::printf("}\n");
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> files;
  upe::Axis up = upe::Axis::infer, forward = upe::Axis::infer;
  float scale = 0.0f;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--up" || a == "--forward") && i + 1 < argc) {
      if (!parse_axis(argv[++i], a == "--up" ? up : forward)) {
        std::fprintf(stderr, "upe-inspect: %s wants +X, -X, +Y, -Y, +Z or -Z\n", a.c_str());
        return 2;
      }
    } else if (a == "--scale" && i + 1 < argc) {
      scale = std::strtof(argv[++i], nullptr);
    } else {
      files.push_back(a);
    }
  }
  if (files.empty() || files.size() > 2) {
    std::fprintf(stderr, "usage: upe-inspect FILE.bvh | FILE.asf FILE.amc [--up AXIS] [--forward AXIS] [--scale S]\n");
    return 2;
  }
  upe::Skeleton skel;
  upe::Motion motion;
  upe::convention::Resolved conv;
  if (files.size() == 2 || ends_with(files[0], ".asf")) {
    if (files.size() != 2)
      return fail(files[0], upe::Status::error(upe::ErrorCode::invalid_argument, "an ASF needs its AMC"));
    upe::AsfAmcOptions o;
    o.up = up;
    o.forward = forward;
    o.scale = scale;
    if (auto st = upe::read_asf_amc_files(files[0], files[1], o, skel, motion, nullptr, &conv); !st)
      return fail(files[0], st);
  } else {
    upe::BvhOptions o;
    o.up = up;
    o.forward = forward;
    o.scale = scale;
    if (auto st = upe::read_bvh_file(files[0], o, skel, motion, nullptr, &conv); !st) return fail(files[0], st);
  }
  // World joints of the sampled frames, in upe's convention.
  upe::convention::Samples samples;
  if (auto st = upe::convention::sample_clip(skel, motion, samples); !st) return fail(files[0], st);
  std::printf("{\"file\": ");
  print_json_string(files[0]);
  std::printf(", \"frames\": %d, \"joints\": [", motion.frame_count);
  for (std::size_t j = 0; j < skel.names.size(); ++j) {
    if (j) std::printf(", ");
    print_json_string(skel.names[j]);
  }
  std::printf("], \"up\": \"%s\", \"forward\": \"%s\", \"facing\": \"%s\", \"facing_cue\": \"%s\", \"unit\": ",
              upe::axis_name(conv.source_up), upe::axis_name(conv.source_forward),
              conv.facing == upe::Axis::infer ? "unknown" : upe::axis_name(conv.facing), conv.facing_cue);
  print_json_string(conv.unit_name);
  std::printf(", \"scale\": %.17g, \"height\": %.17g, \"pelvis_height\": %.17g, \"up_votes\": %d, \"votes\": %d",
              conv.scale, conv.source_height, conv.pelvis_height, conv.up_votes, conv.votes);
  std::printf(", \"pelvis\": ");
  print_json_string(conv.pelvis >= 0 ? skel.names[static_cast<std::size_t>(conv.pelvis)] : std::string());
  std::printf(", \"samples\": [");
  for (std::size_t k = 0; k < samples.count(); ++k) std::printf(k ? ", %d" : "%d", samples.frames[k]);
  std::printf("], \"world\": [");
  for (std::size_t k = 0; k < samples.count(); ++k) {
    std::printf(k ? ", [" : "[");
    for (std::size_t j = 0; j < skel.names.size(); ++j) {
      const glm::dvec3& p = samples.at(k, j);
      std::printf(j ? ", [%.9g, %.9g, %.9g]" : "[%.9g, %.9g, %.9g]", p.x, p.y, p.z);
    }
    std::printf("]");
  }
  std::printf("]}\n");
  return 0;
}
