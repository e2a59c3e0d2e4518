// The runtime-core demo: load a skeleton and clip from a BVH file, run FK
// over every frame, feed root-relative joint positions to an MLP loaded from
// a weights file, and print what happened and how long each stage took.
//
//   upe_fk_mlp_demo CLIP.bvh NET.upew [NETWORK_NAME]
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/weights/read_file.hpp"

namespace {

int fail(const char* what, const upe::Status& st) {
  std::fprintf(stderr, "error: %s: %s (%s)\n", what, st.message(), upe::error_code_name(st.code()));
  return 1;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s CLIP.bvh NET.upew [NETWORK_NAME]\n", argv[0]);
    return 2;
  }
  const std::string network = argc > 3 ? argv[3] : "mlp";

  upe::Skeleton skeleton;
  upe::Motion clip;
  upe::BvhInfo info;
  if (upe::Status st = upe::read_bvh_file(argv[1], {}, skeleton, clip, &info); !st) return fail("reading BVH", st);
  if (upe::Status st = upe::validate_skeleton(skeleton); !st) return fail("skeleton", st);
  std::printf("BVH %s: %d joints, %d frames at %.1f Hz, unit %s (%.5f m per unit), up %s, forward %s\n", argv[1],
              skeleton.joint_count(), clip.frame_count, clip.frame_time > 0 ? 1.0 / clip.frame_time : 0.0,
              info.unit_name, static_cast<double>(info.scale_applied), upe::axis_name(info.source_up),
              upe::axis_name(info.source_forward));

  // FK over the whole clip as one batch.
  const std::size_t n = static_cast<std::size_t>(skeleton.joint_count());
  std::vector<glm::vec3> world(n * static_cast<std::size_t>(clip.frame_count));
  upe::FkJob fk;
  fk.skeleton = &skeleton;
  fk.batch = clip.frame_count;
  fk.local_rotations = clip.local_rotations;
  fk.root_translations = clip.root_translations;
  fk.local_translations = clip.local_translations;
  fk.world_positions = world;
  auto t0 = std::chrono::steady_clock::now();
  if (upe::Status st = fk.run(); !st) return fail("FK", st);
  const double fk_seconds = seconds_since(t0);
  float min_y = 1e9f, max_y = -1e9f;
  for (std::size_t j = 0; j < n; ++j) {
    min_y = std::min(min_y, world[j].y);
    max_y = std::max(max_y, world[j].y);
  }
  std::printf("FK: %.3f us per frame; frame 0 spans y = %.3f .. %.3f m, root at (%.3f, %.3f, %.3f)\n",
              1e6 * fk_seconds / clip.frame_count, static_cast<double>(min_y), static_cast<double>(max_y),
              static_cast<double>(world[0].x), static_cast<double>(world[0].y), static_cast<double>(world[0].z));

  // The MLP, loaded and validated from the weights file.
  std::vector<std::uint8_t> bytes;
  upe::WeightsFile file;
  upe::Mlp mlp;
  upe::MlpContext ctx;
  if (upe::Status st = upe::read_file_bytes(argv[2], bytes); !st) return fail("reading weights", st);
  if (upe::Status st = upe::WeightsFile::parse(bytes, file); !st) return fail("weights file", st);
  if (upe::Status st = upe::load_mlp(file, network, mlp); !st) return fail("loading MLP", st);
  if (upe::Status st = upe::MlpContext::create(mlp, 1, ctx); !st) return fail("MLP context", st);
  std::printf("MLP '%s': %d layers, %d -> %d, %zu parameters, %s weights, %s kernels\n", network.c_str(),
              mlp.layer_count(), mlp.input_size(), mlp.output_size(), mlp.parameter_count(),
              upe::storage_name(mlp.storage()), upe::Mlp::backend_name());

  // Input: root-relative joint positions of the first joints, zero-padded to
  // the network's input size (the shipped per-skeleton networks of issue 3
  // take exactly their skeleton's joints).
  std::vector<float> input(static_cast<std::size_t>(mlp.input_size()), 0.0f);
  std::vector<float> output(static_cast<std::size_t>(mlp.output_size()));
  double mlp_seconds = 0.0, checksum = 0.0;
  for (int f = 0; f < clip.frame_count; ++f) {
    const glm::vec3* frame = world.data() + static_cast<std::size_t>(f) * n;
    for (std::size_t i = 0; i < input.size(); ++i) {
      const std::size_t joint = i / 3;
      input[i] = joint < n ? (frame[joint] - frame[0])[static_cast<int>(i % 3)] : 0.0f;
    }
    t0 = std::chrono::steady_clock::now();
    if (upe::Status st = mlp.run(ctx, input, output); !st) return fail("MLP run", st);
    mlp_seconds += seconds_since(t0);
    for (float v : output) checksum += static_cast<double>(v);
  }
  std::printf("MLP: %.3f us per frame over %d frames; output[0] of the last frame = %.6f, sum of outputs = %.6f\n",
              1e6 * mlp_seconds / clip.frame_count, clip.frame_count, static_cast<double>(output[0]), checksum);
  return 0;
}
