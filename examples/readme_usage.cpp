// The README's usage example, compiled and run by CI so that it stays true.
#include <cstdio>
#include <vector>

#include "upe/fk.hpp"
#include "upe/io/bvh.hpp"
#include "upe/mlp/load_mlp.hpp"
#include "upe/weights/read_file.hpp"

static int fail(const char* why) {
  std::fprintf(stderr, "%s\n", why);
  return 1;
}

int main(int argc, char** argv) {
  if (argc < 3) return fail("usage: readme_usage CLIP.bvh NET.upew");
  // --- README snippet begins ---
  upe::Skeleton skel;
  upe::Motion clip;  // metres, Y-up, facing +Z
  if (upe::Status st = upe::read_bvh_file(argv[1], {}, skel, clip); !st) return fail(st.message());
  std::vector<glm::vec3> joints(static_cast<std::size_t>(skel.joint_count()));  // caller-owned buffers
  upe::FkJob fk{&skel, 1, clip.frame_rotations(0), {&clip.root_translations[0], 1}, {}, joints, {}};
  if (upe::Status st = fk.run(); !st) return fail(st.message());  // errors are values, never exceptions
  std::vector<std::uint8_t> bytes;
  upe::WeightsFile file;  // a validated view over the bytes
  upe::Mlp net;           // immutable once loaded: share it between threads
  upe::MlpContext ctx;    // per-caller scratch
  if (!upe::read_file_bytes(argv[2], bytes) || !upe::WeightsFile::parse(bytes, file) ||
      !upe::load_mlp(file, "mlp", net) || !upe::MlpContext::create(net, 1, ctx))
    return fail("cannot load the network");
  std::vector<float> in(static_cast<std::size_t>(net.input_size()), 0.1f),
      out(static_cast<std::size_t>(net.output_size()));
  if (upe::Status st = net.run(ctx, in, out); !st) return fail(st.message());  // no allocation
  // --- README snippet ends ---
  std::printf("readme usage ok: %d joints, head of the chain at y=%.3f, out[0]=%.5f\n", skel.joint_count(),
              static_cast<double>(joints.back().y), static_cast<double>(out[0]));
  return 0;
}
