// Sequence helpers: a whole clip to a latent sequence (per frame the pose
// latent z, the shape latent z_o and one root-track row, plus the start and the
// root height) and a latent sequence onto any skeleton. The interface a
// text-to-motion (or other latent-space) model's output goes through.
//
// encode_clip / decode_clip work on caller-owned spans and neither allocate
// nor throw; encode_sequence / decode_sequence size their outputs first.
// Contract: training/MODULE_CONTRACT.md section 0.2
// LatentSequence fields and call rules: docs/RUNTIME.md, "retarget/sequence.hpp".
#pragma once

#include <cstddef>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/motion.hpp"
#include "upe/retarget/mapped_target.hpp"
#include "upe/retarget/normalise.hpp"
#include "upe/retarget/retarget.hpp"

namespace upe {

struct LatentSequence {
  int frame_count = 0;
  int z_dim = 0;
  int latent_size = 0;      // z_dim + shape_dim
  double frame_time = 0.0;  // seconds per frame
  float root_height = 0.0f;
  RootFrame start;
  std::vector<float> latents;          // frame_count * latent_size
  std::vector<RootMotion> root_track;  // frame_count

  [[nodiscard]] Span<const float> latent(int f) const {
    return Span<const float>(latents.data() + static_cast<std::size_t>(f) * static_cast<std::size_t>(latent_size),
                             static_cast<std::size_t>(latent_size));
  }
  [[nodiscard]] Span<const float> z(int f) const {
    return Span<const float>(latents.data() + static_cast<std::size_t>(f) * static_cast<std::size_t>(latent_size),
                             static_cast<std::size_t>(z_dim));
  }
  // An empty sequence of `frames` frames for this core (for generators to fill).
  [[nodiscard]] static Status allocate(const CoreModel& core, int frames, double frame_time, float root_height,
                                       LatentSequence& out) {
    if (frames < 1) return Status::error(ErrorCode::invalid_argument, "LatentSequence: %d frames", frames);
    out = LatentSequence();
    out.frame_count = frames;
    out.z_dim = core.z_dim();
    out.latent_size = core.latent_size();
    out.frame_time = frame_time;
    out.root_height = root_height;
    out.latents.assign(static_cast<std::size_t>(frames) * static_cast<std::size_t>(out.latent_size), 0.0f);
    out.root_track.assign(static_cast<std::size_t>(frames), RootMotion());
    return Status::ok();
  }
};

namespace detail {
[[nodiscard]] inline Status check_clip_spans(const char* what, int frames, std::size_t joints, std::size_t latent,
                                             std::size_t n_rot, std::size_t n_root, std::size_t n_lat,
                                             std::size_t n_track) {
  const std::size_t F = static_cast<std::size_t>(frames);
  if (frames < 1 || n_rot != F * joints || n_root != F || n_lat != F * latent || n_track != F)
    return Status::error(
        ErrorCode::size_mismatch,
        "%s: %d frames of %zu joints / latent %zu need %zu rotations, %zu roots, %zu latent floats and "
        "%zu track rows; got %zu, %zu, %zu, %zu",
        what, frames, joints, latent, F * joints, F, F * latent, F, n_rot, n_root, n_lat, n_track);
  return Status::ok();
}
}  // namespace detail

// frames poses of the context's source skeleton (rotations: frames * joints,
// roots: frames joint-0 translations) -> latents (frames * latent_size),
// track rows (frames) and the start frame. timing: optional, summed over frames.
[[nodiscard]] inline Status encode_clip(RetargetContext& ctx, Span<const glm::quat> rotations,
                                        Span<const glm::vec3> roots, int frames, Span<float> latents,
                                        Span<RootMotion> track, RootFrame& start, RetargetTiming* timing = nullptr) {
  if (!ctx.has_source()) return Status::error(ErrorCode::invalid_argument, "encode_clip: the context has no source");
  const std::size_t J = static_cast<std::size_t>(ctx.source_skeleton().joint_count());
  const std::size_t L = static_cast<std::size_t>(ctx.latent_size());
  UPE_TRY(detail::check_clip_spans("encode_clip", frames, J, L, rotations.size(), roots.size(), latents.size(),
                                   track.size()));
  ctx.reset();
  for (std::size_t f = 0; f < static_cast<std::size_t>(frames); ++f) {
    RootFrame fr;
    UPE_TRY(ctx.encode(rotations.subspan(f * J, J), roots.subspan(f, 1), latents.subspan(f * L, L), track.subspan(f, 1),
                       1, Span<RootFrame>(&fr, 1)));
    if (f == 0) start = fr;
    if (timing != nullptr) *timing += ctx.timing();
  }
  return Status::ok();
}

// The same from world joint positions (frames * source joints).
[[nodiscard]] inline Status encode_clip_positions(RetargetContext& ctx, Span<const glm::vec3> world, int frames,
                                                  Span<float> latents, Span<RootMotion> track, RootFrame& start,
                                                  RetargetTiming* timing = nullptr) {
  if (!ctx.has_source())
    return Status::error(ErrorCode::invalid_argument, "encode_clip_positions: the context has no source");
  const std::size_t J = static_cast<std::size_t>(ctx.source_skeleton().joint_count());
  const std::size_t L = static_cast<std::size_t>(ctx.latent_size());
  UPE_TRY(detail::check_clip_spans("encode_clip_positions", frames, J, L, world.size(),
                                   static_cast<std::size_t>(frames), latents.size(), track.size()));
  ctx.reset();
  for (std::size_t f = 0; f < static_cast<std::size_t>(frames); ++f) {
    RootFrame fr;
    UPE_TRY(ctx.encode_positions(world.subspan(f * J, J), latents.subspan(f * L, L), track.subspan(f, 1), 1,
                                 Span<RootFrame>(&fr, 1)));
    if (f == 0) start = fr;
    if (timing != nullptr) *timing += ctx.timing();
  }
  return Status::ok();
}

// latents + track + start -> frames poses of the context's target skeleton.
// Ctx: RetargetContext (with a target module) or MappedTargetContext. The
// track is scaled by the context's root_scale() (see decode_sequence for
// rescaling to a sequence's root height).
template <class Ctx>
[[nodiscard]] inline Status decode_clip(Ctx& ctx, Span<const float> latents, Span<const RootMotion> track,
                                        const RootFrame& start, int frames, Span<glm::quat> rotations,
                                        Span<glm::vec3> roots, RetargetTiming* timing = nullptr) {
  const std::size_t J = static_cast<std::size_t>(ctx.target_skeleton().joint_count());
  const std::size_t L = track.empty() || frames < 1 ? 0 : latents.size() / static_cast<std::size_t>(frames);
  UPE_TRY(detail::check_clip_spans("decode_clip", frames, J, L, rotations.size(), roots.size(), latents.size(),
                                   track.size()));
  ctx.reset();
  for (std::size_t f = 0; f < static_cast<std::size_t>(frames); ++f) {
    UPE_TRY(ctx.decode(latents.subspan(f * L, L), track.subspan(f, 1), rotations.subspan(f * J, J), roots.subspan(f, 1),
                       1, f == 0 ? Span<const RootFrame>(&start, 1) : Span<const RootFrame>()));
    if (timing != nullptr) *timing += ctx.timing();
  }
  return Status::ok();
}

// A clip (any Motion of the context's source skeleton; local translation
// channels included) -> a latent sequence. Allocates `out`.
[[nodiscard]] inline Status encode_sequence(RetargetContext& ctx, const Motion& clip, LatentSequence& out,
                                            RetargetTiming* timing = nullptr) {
  if (!ctx.has_source() || ctx.core() == nullptr)
    return Status::error(ErrorCode::invalid_argument, "encode_sequence: the context has no source");
  const Skeleton& s = ctx.source_skeleton();
  const std::size_t J = static_cast<std::size_t>(s.joint_count());
  if (clip.joint_count != s.joint_count() || clip.frame_count < 1 ||
      clip.local_rotations.size() != J * static_cast<std::size_t>(clip.frame_count) ||
      clip.root_translations.size() != static_cast<std::size_t>(clip.frame_count))
    return Status::error(ErrorCode::size_mismatch,
                         "encode_sequence: the clip has %d joints x %d frames, the source skeleton %zu joints",
                         clip.joint_count, clip.frame_count, J);
  UPE_TRY(LatentSequence::allocate(*ctx.core(), clip.frame_count, clip.frame_time, ctx.source_root_height(), out));
  if (clip.local_translations.empty())
    return encode_clip(ctx, clip.local_rotations, clip.root_translations, clip.frame_count, out.latents, out.root_track,
                       out.start, timing);
  std::vector<glm::vec3> world(J * static_cast<std::size_t>(clip.frame_count));
  FkJob fk{&s, clip.frame_count, clip.local_rotations, clip.root_translations, clip.local_translations, world, {}};
  UPE_TRY(fk.run());
  return encode_clip_positions(ctx, world, clip.frame_count, out.latents, out.root_track, out.start, timing);
}

// A latent sequence -> a clip of the context's target skeleton. When
// seq.root_height > 0 the context's root scale is set to its target root
// height / seq.root_height first (and stays so). Allocates `out`.
template <class Ctx>
[[nodiscard]] inline Status decode_sequence(Ctx& ctx, const LatentSequence& seq, Motion& out,
                                            RetargetTiming* timing = nullptr) {
  if (seq.frame_count < 1 || seq.latent_size < 1 ||
      seq.latents.size() != static_cast<std::size_t>(seq.frame_count) * static_cast<std::size_t>(seq.latent_size) ||
      seq.root_track.size() != static_cast<std::size_t>(seq.frame_count))
    return Status::error(ErrorCode::size_mismatch, "decode_sequence: the sequence's arrays do not match %d frames",
                         seq.frame_count);
  if (seq.root_height > 0.0f && ctx.target_root_height() > 0.0f)
    UPE_TRY(ctx.set_root_scale(ctx.target_root_height() / seq.root_height));
  const Skeleton& t = ctx.target_skeleton();
  const std::size_t J = static_cast<std::size_t>(t.joint_count());
  Motion m;
  m.frame_count = seq.frame_count;
  m.joint_count = t.joint_count();
  m.frame_time = seq.frame_time;
  m.local_rotations.resize(J * static_cast<std::size_t>(seq.frame_count));
  m.root_translations.resize(static_cast<std::size_t>(seq.frame_count));
  UPE_TRY(decode_clip(ctx, seq.latents, seq.root_track, seq.start, seq.frame_count, m.local_rotations,
                      m.root_translations, timing));
  out = std::move(m);
  return Status::ok();
}

}  // namespace upe
