// Decoding onto a skeleton that has no module of its own (a glTF character, a
// rig from another tool): the anchor is decoded under the character's
// proportions and its joints, mapped by name (joint_map.hpp), are the targets
// of the gradient IK refiner on the character's own skeleton.
//
// Models are shared and immutable; a MappedTargetContext is per group of up to
// max_batch characters of the same skeleton. create() allocates; decode()
// neither allocates nor throws.
// Contract: training/MODULE_CONTRACT.md sections 1 and 2
// Pipeline, anchor offsets, size, root motion: docs/RUNTIME.md, "retarget/mapped_target.hpp".
#pragma once

#include <chrono>
#include <cmath>
#include <cstddef>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/ik/ik_refiner.hpp"
#include "upe/ik/leg_ik.hpp"
#include "upe/retarget/foot_lock.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/model.hpp"
#include "upe/retarget/normalise.hpp"
#include "upe/retarget/retarget.hpp"

namespace upe {

// 156 anchor offsets (metres) for a skeleton mapped by `map` (see the file comment).
[[nodiscard]] inline Status anchor_offsets_from_map(const CoreModel& core, const Skeleton& s, const JointMap& map,
                                                    Span<float> out) {
  const Skeleton& a = core.anchor_skeleton();
  if (a.joint_count() != kAnchorJointCount)
    return Status::error(ErrorCode::bad_skeleton, "anchor_offsets_from_map: the core file has no anchor SKEL");
  if (out.size() != static_cast<std::size_t>(kAnchorPose))
    return Status::error(ErrorCode::size_mismatch, "anchor_offsets_from_map: %zu floats, need %d", out.size(),
                         kAnchorPose);
  UPE_TRY(validate_skeleton(s));
  for (int j : map.joint)
    if (j >= s.joint_count())
      return Status::error(ErrorCode::invalid_argument, "anchor_offsets_from_map: map names joint %d of %d", j,
                           s.joint_count());
  std::vector<glm::vec3> P(static_cast<std::size_t>(s.joint_count()));
  FkJob fk{&s, 1, s.rest_rotations, {}, {}, P, {}};
  UPE_TRY(fk.run());
  std::vector<float> len(kAnchorJointCount, -1.0f), neutral(kAnchorJointCount, 0.0f);
  for (int j = 1; j < kAnchorJointCount; ++j)
    neutral[static_cast<std::size_t>(j)] = glm::length(a.rest_translations[static_cast<std::size_t>(j)]);
  double measured = 0.0, reference = 0.0;
  for (int j = 1; j < kAnchorJointCount; ++j) {
    if (map.joint[j] < 0) continue;
    // Nearest mapped anchor ancestor.
    int m = a.parents[static_cast<std::size_t>(j)];
    float chain = neutral[static_cast<std::size_t>(j)];
    while (m > 0 && map.joint[m] < 0) {
      chain += neutral[static_cast<std::size_t>(m)];
      m = a.parents[static_cast<std::size_t>(m)];
    }
    if (m < 0 || map.joint[m] < 0 || !(chain > 1e-6f)) continue;
    const float d = glm::length(P[static_cast<std::size_t>(map.joint[j])] - P[static_cast<std::size_t>(map.joint[m])]);
    measured += d;
    reference += chain;
    for (int k = j; k != m; k = a.parents[static_cast<std::size_t>(k)])
      len[static_cast<std::size_t>(k)] = d * neutral[static_cast<std::size_t>(k)] / chain;
  }
  if (!(reference > 0.0) || !(measured > 0.0))
    return Status::error(ErrorCode::unknown_joint, "anchor_offsets_from_map: no two mapped joints form a bone");
  const float scale = static_cast<float>(measured / reference);
  for (int j = 0; j < kAnchorJointCount; ++j) {
    const glm::vec3 n = a.rest_translations[static_cast<std::size_t>(j)];
    const float nl = neutral[static_cast<std::size_t>(j)];
    const float l = j == 0                                     ? 0.0f
                    : len[static_cast<std::size_t>(j)] >= 0.0f ? len[static_cast<std::size_t>(j)]
                                                               : nl * scale;
    const glm::vec3 v = nl > 1e-9f ? n * (l / nl) : glm::vec3(0.0f);
    out[3 * static_cast<std::size_t>(j)] = v.x;
    out[3 * static_cast<std::size_t>(j) + 1] = v.y;
    out[3 * static_cast<std::size_t>(j) + 2] = v.z;
  }
  return Status::ok();
}

struct MappedTargetOptions {
  IkSettings ik = retarget_ik_settings();  // per-frame refiner (warm start); solve_root_translation is forced on
  int first_frame_iterations = 60;         // first frame (and after reset()): from the rest pose
  float end_effector_weight = 2.0f;        // weight of mapped wrists, ankles, toes and head (other mapped joints 1)
  float root_scale = 0.0f;                 // > 0: use this instead of root heights
  bool measure_timing = false;             // fill timing() (pose_decoder, refine, root)
  bool normalise_size = true;              // decode at the neutral anchor size, scale the result (file comment)
  std::vector<IkJointLimit> ik_limits;     // empty or one per target joint
  // Planted feet (RootMotion::contacts from the encoding RetargetContext):
  // pinned where the contact began, eased back over contact_release_frames.
  bool foot_contacts = true;
  int contact_release_frames = 6;
  float contact_leash = 0.3f;  // x the character's root height (see RetargetOptions::contact_leash)
  bool leg_ik = true;          // planted ankles exactly on their pins after the refiner (RetargetOptions::leg_ik)
};

class MappedTargetContext {
 public:
  // target: the character's skeleton (any joints, rest rotations allowed).
  // map: its joints per anchor joint (map_joints_by_name). source_root_height:
  // the root height the latents' root tracks are in (RetargetContext::
  // source_root_height() of the encoding context); 0: no scaling unless
  // options.root_scale is set.
  [[nodiscard]] static Status create(const CoreModel& core, const Skeleton& target, const JointMap& map, int max_batch,
                                     const MappedTargetOptions& options, MappedTargetContext& out,
                                     float source_root_height = 0.0f) {
    if (max_batch < 1 || max_batch > 65536)
      return Status::error(ErrorCode::invalid_argument, "MappedTargetContext: max_batch %d is not in 1..65536",
                           max_batch);
    UPE_TRY(validate_skeleton(target));
    if (map[AnchorJoint::pelvis] < 0 || map[AnchorJoint::left_hip] < 0 || map[AnchorJoint::right_hip] < 0)
      return Status::error(ErrorCode::unknown_joint, "MappedTargetContext: pelvis and both hips must be mapped");
    if (options.first_frame_iterations < 0 || options.first_frame_iterations > 1000 ||
        !(options.end_effector_weight > 0.0f) || options.contact_release_frames < 0)
      return Status::error(ErrorCode::invalid_argument,
                           "MappedTargetContext: first_frame_iterations must be in 0..1000, end_effector_weight > 0, "
                           "contact_release_frames >= 0");
    MappedTargetContext c;
    c.core_ = &core;
    c.skel_ = target;
    c.map_ = map;
    c.max_batch_ = max_batch;
    c.options_ = options;
    const std::size_t n = static_cast<std::size_t>(target.joint_count());
    const std::size_t B = static_cast<std::size_t>(max_batch);
    c.n_ = n;
    // Offsets -> projection, once.
    c.anchor_offsets_.resize(kAnchorPose);
    UPE_TRY(anchor_offsets_from_map(core, target, map, c.anchor_offsets_));
    // Size: the decoder runs at the neutral anchor's size (the character's
    // proportions divided by its overall scale k), its output is scaled by k.
    {
      double sum = 0.0, ref = 0.0;
      for (int j = 1; j < kAnchorJointCount; ++j) {
        const std::size_t i = 3 * static_cast<std::size_t>(j);
        sum += glm::length(glm::vec3(c.anchor_offsets_[i], c.anchor_offsets_[i + 1], c.anchor_offsets_[i + 2]));
        ref += glm::length(core.anchor_skeleton().rest_translations[static_cast<std::size_t>(j)]);
      }
      c.size_ = options.normalise_size && ref > 0.0 && sum > 0.0 ? static_cast<float>(sum / ref) : 1.0f;
    }
    c.proj_.resize(static_cast<std::size_t>(core.proj_dim()));
    {
      std::vector<float> at_size(c.anchor_offsets_);
      for (float& v : at_size) v /= c.size_;
      MlpContext tmp;
      UPE_TRY(MlpContext::create_for_width(core.max_padded_width(), 1, tmp));
      std::vector<float> scratch(static_cast<std::size_t>(kAnchorPose));
      UPE_TRY(core.offset_proj().run(tmp, at_size, c.proj_, scratch));
    }
    // Refiner weights: mapped joints 1, end effectors more, the rest 0.
    std::vector<float> w(n, 0.0f);
    for (int a = 0; a < kAnchorJointCount; ++a) {
      const int j = map.joint[a];
      if (j < 0) continue;
      using A = AnchorJoint;
      bool effector = false;
      for (A e : {A::left_ankle, A::right_ankle, A::left_foot, A::right_foot, A::head, A::left_wrist, A::right_wrist})
        effector = effector || a == anchor_index(e);
      w[static_cast<std::size_t>(j)] = effector ? options.end_effector_weight : 1.0f;
    }
    IkSettings per_frame = options.ik;
    per_frame.solve_root_translation = true;
    IkSettings first = per_frame;
    first.max_iterations = options.first_frame_iterations;
    UPE_TRY(IkRefiner::create(target, per_frame, w, options.ik_limits, c.refiner_));
    UPE_TRY(IkRefiner::create(target, first, w, options.ik_limits, c.first_refiner_));
    UPE_TRY(IkContext::create(c.refiner_, c.ik_ctx_));
    // Rest pose: pelvis position, facing, root height.
    c.rest_pos_.resize(n);
    FkJob fk{&c.skel_, 1, c.skel_.rest_rotations, {}, {}, c.rest_pos_, {}};
    UPE_TRY(fk.run());
    float lo = c.rest_pos_[0].y;
    for (const glm::vec3& p : c.rest_pos_) lo = std::min(lo, p.y);
    const glm::vec3 pelvis = c.rest_pos_[static_cast<std::size_t>(map[AnchorJoint::pelvis])];
    c.root_height_ = pelvis.y - lo;
    c.rest_facing_ = facing_yaw(glm::dvec3(c.rest_pos_[static_cast<std::size_t>(map[AnchorJoint::left_hip])]),
                                glm::dvec3(c.rest_pos_[static_cast<std::size_t>(map[AnchorJoint::right_hip])]));
    c.root_scale_ = options.root_scale > 0.0f                              ? options.root_scale
                    : (source_root_height > 0.0f && c.root_height_ > 0.0f) ? c.root_height_ / source_root_height
                                                                           : 1.0f;
    const std::size_t Z = static_cast<std::size_t>(core.z_dim()), P = static_cast<std::size_t>(core.proj_dim());
    c.dec_in_.resize(B * (Z + P));
    c.anchor_.resize(B * kAnchorPose);
    c.scratch_.resize(B * (Z + P));
    c.targets_.resize(n);
    c.fk_pos_.resize(n);
    c.fk_rot_.resize(n);
    legs_from_map(c.skel_, c.map_, c.legs_);
    c.prev_rot_.resize(B * n);
    c.prev_root_.resize(B);
    c.frame_.resize(B);
    c.started_.assign(B, 0);
    c.results_.assign(B, IkResult());
    c.locks_.assign(B * kFeet, FootLock());
    UPE_TRY(MlpContext::create_for_width(core.max_padded_width(), max_batch, c.mlp_));
    out = std::move(c);
    return Status::ok();
  }

  [[nodiscard]] int max_batch() const { return max_batch_; }
  [[nodiscard]] float root_scale() const { return root_scale_; }
  [[nodiscard]] Status set_root_scale(float s) {
    if (!(s > 0.0f) || !std::isfinite(s))
      return Status::error(ErrorCode::invalid_argument, "set_root_scale: %g is not a positive finite scale",
                           static_cast<double>(s));
    root_scale_ = s;
    return Status::ok();
  }
  [[nodiscard]] float target_root_height() const { return root_height_; }
  [[nodiscard]] const Skeleton& target_skeleton() const { return skel_; }
  [[nodiscard]] const JointMap& joint_map() const { return map_; }
  [[nodiscard]] Span<const float> anchor_offsets() const { return anchor_offsets_; }
  // The character's overall size relative to the core's neutral anchor (1 with normalise_size off).
  [[nodiscard]] float size() const { return size_; }
  [[nodiscard]] const RetargetTiming& timing() const { return timing_; }
  // Refiner results of the last decode, per character in 0..max_batch-1. The
  // checked form: invalid_argument for a character out of range.
  [[nodiscard]] Status ik_result(int character, IkResult& out) const {
    if (character < 0 || static_cast<std::size_t>(character) >= results_.size())
      return Status::error(ErrorCode::invalid_argument, "ik_result: character %d is not in 0..%zu", character,
                           results_.size() == 0 ? std::size_t{0} : results_.size() - 1);
    out = results_[static_cast<std::size_t>(character)];
    return Status::ok();
  }
  // The same, unchecked form: out of range gives an empty result (iterations 0,
  // errors 0, not converged), never another character's.
  [[nodiscard]] const IkResult& ik_result(int character) const {
    static const IkResult kNone{};
    return character >= 0 && static_cast<std::size_t>(character) < results_.size()
               ? results_[static_cast<std::size_t>(character)]
               : kNone;
  }
  // World targets of the last decode for character 0 (joint_count entries; unmapped joints are stale).
  [[nodiscard]] Span<const glm::vec3> last_targets() const { return targets_; }
  void reset() {
    for (auto& s : started_) s = 0;
  }

  // Same contract as RetargetContext::decode: latents (batch * latent_size, z
  // used), root-motion rows in source units (scaled here), starts for
  // characters that have not started. Out: target local rotations (batch *
  // joints) and joint 0 translations (batch).
  [[nodiscard]] Status decode(Span<const float> latents, Span<const RootMotion> motion, Span<glm::quat> local_rotations,
                              Span<glm::vec3> root_translations, int batch = 1, Span<const RootFrame> starts = {}) {
    if (core_ == nullptr)
      return Status::error(ErrorCode::invalid_argument, "MappedTargetContext::decode: context not created");
    if (batch < 1 || batch > max_batch_)
      return Status::error(ErrorCode::size_mismatch, "MappedTargetContext::decode: batch %d, the context holds 1..%d",
                           batch, max_batch_);
    const std::size_t B = static_cast<std::size_t>(batch);
    const std::size_t L = static_cast<std::size_t>(core_->latent_size());
    const std::size_t Z = static_cast<std::size_t>(core_->z_dim());
    const std::size_t P = static_cast<std::size_t>(core_->proj_dim());
    if (latents.size() != B * L || motion.size() != B || local_rotations.size() != B * n_ ||
        root_translations.size() != B || (!starts.empty() && starts.size() != B))
      return Status::error(ErrorCode::size_mismatch,
                           "MappedTargetContext::decode: spans do not match %d characters (latent %zu, %zu joints)",
                           batch, L, n_);
    timing_ = RetargetTiming();
    auto t = now();
    for (std::size_t b = 0; b < B; ++b) {
      float* row = dec_in_.data() + b * (Z + P);
      for (std::size_t i = 0; i < Z; ++i) row[i] = latents[b * L + i];
      for (std::size_t i = 0; i < P; ++i) row[Z + i] = proj_[i];
    }
    UPE_TRY(core_->pose_decoder().run(mlp_, Span<const float>(dec_in_.data(), B * (Z + P)),
                                      Span<float>(anchor_.data(), B * kAnchorPose), scratch_, batch));
    timing_.pose_decoder += since(t);
    for (std::size_t b = 0; b < B; ++b) {
      t = now();
      RootMotion m = motion[b];
      m.dx *= root_scale_;
      m.dz *= root_scale_;
      m.h *= root_scale_;
      const bool first = !started_[b];
      RootFrame f;
      if (first) {
        RootFrame s = starts.empty() ? RootFrame() : starts[b];
        s.root *= static_cast<double>(root_scale_);
        f = advance_root(s, m, true);
      } else {
        f = advance_root(frame_[b], m, false);
      }
      frame_[b] = f;
      const float* A = anchor_.data() + b * kAnchorPose;
      for (int a = 0; a < kAnchorJointCount; ++a) {
        const int j = map_.joint[a];
        if (j < 0) continue;
        const glm::vec3 q = size_ * glm::vec3(A[3 * a], A[3 * a + 1], A[3 * a + 2]);
        targets_[static_cast<std::size_t>(j)] = denormalise_point(f, q);
      }
      uint32_t planted = 0;
      if (options_.foot_contacts) planted = apply_foot_locks(b, first, m.contacts);
      timing_.root += since(t);
      t = now();
      glm::quat* R = local_rotations.data() + b * n_;
      glm::quat* prev = prev_rot_.data() + b * n_;
      glm::vec3 root_t;
      const std::size_t pelvis = static_cast<std::size_t>(map_[AnchorJoint::pelvis]);
      if (first) {
        // Rest pose turned to this frame's facing, pelvis on its target.
        for (std::size_t j = 0; j < n_; ++j) R[j] = skel_.rest_rotations[j];
        R[0] = glm::normalize(quat_y(f.theta - rest_facing_) * R[0]);
        root_t = skel_.rest_translations[0];
      } else {
        for (std::size_t j = 0; j < n_; ++j) R[j] = prev[j];
        root_t = prev_root_[b];
      }
      FkJob fk{&skel_, 1, Span<const glm::quat>(R, n_), Span<const glm::vec3>(&root_t, 1), {}, fk_pos_, {}};
      UPE_TRY(fk.run());
      root_t += targets_[pelvis] - fk_pos_[pelvis];
      IkResult res;
      const IkRefiner& r = first ? first_refiner_ : refiner_;
      UPE_TRY(r.run(ik_ctx_, targets_, Span<glm::quat>(R, n_), root_t, &res));
      results_[b] = res;
      for (std::size_t j = 0; j < n_; ++j) prev[j] = R[j];  // warm start: the refiner's own solution
      if (options_.leg_ik && planted != 0) UPE_TRY(pin_legs(R, root_t, planted));
      prev_root_[b] = root_t;
      root_translations[b] = root_t;
      started_[b] = 1;
      timing_.refine += since(t);
    }
    return Status::ok();
  }

 private:
  static constexpr std::size_t kFeet = kFootCount;  // kAnchorFeet: ankles, toe bases (RootMotion::contacts bits)
  // targets_ are world positions here.
  // Returns the bits of the feet planted (pinned) this frame.
  [[nodiscard]] uint32_t apply_foot_locks(std::size_t b, bool first, uint32_t bits) {
    const int n = options_.contact_release_frames;
    uint32_t planted = 0;
    for (std::size_t k = 0; k < kFeet; ++k) {
      const int j = map_[kAnchorFeet[k]];
      if (j < 0) continue;
      FootLock& L = locks_[b * kFeet + k];
      if (first) L = FootLock();
      const glm::vec3 predicted = targets_[static_cast<std::size_t>(j)];
      const glm::vec3 want =
          foot_lock_step(L, predicted, (bits & (1u << k)) != 0, n, options_.contact_leash * root_height_);
      targets_[static_cast<std::size_t>(j)] = want;
      if (L.locked) planted |= 1u << k;
    }
    return planted;
  }

  // Planted ankles onto their pins, the foot aimed at a planted toe (leg_ik.hpp).
  [[nodiscard]] Status pin_legs(glm::quat* R, const glm::vec3& root, uint32_t planted) {
    for (int side = 0; side < 2; ++side) {
      const LegChain& c = legs_[side];
      const bool ankle = (planted & (1u << side)) != 0, toe = c.toe >= 0 && (planted & (1u << (2 + side))) != 0;
      if (c.hip < 0 || !ankle) continue;  // a toe-only contact keeps the refiner's leg
      UPE_TRY(solve_leg(skel_, c, targets_[static_cast<std::size_t>(c.ankle)],
                        toe ? &targets_[static_cast<std::size_t>(c.toe)] : nullptr, root, Span<glm::quat>(R, n_),
                        fk_pos_, fk_rot_));
    }
    return Status::ok();
  }

  using Clock = std::chrono::steady_clock;
  [[nodiscard]] Clock::time_point now() const { return options_.measure_timing ? Clock::now() : Clock::time_point(); }
  [[nodiscard]] double since(Clock::time_point t) const {
    return options_.measure_timing ? std::chrono::duration<double, std::micro>(Clock::now() - t).count() : 0.0;
  }

  const CoreModel* core_ = nullptr;
  Skeleton skel_;
  JointMap map_;
  int max_batch_ = 0;
  MappedTargetOptions options_;
  std::size_t n_ = 0;
  float root_scale_ = 1.0f, root_height_ = 0.0f, size_ = 1.0f;
  double rest_facing_ = 0.0;
  std::vector<float> anchor_offsets_, proj_, dec_in_, anchor_, scratch_;
  std::vector<glm::vec3> rest_pos_, targets_, fk_pos_, prev_root_;
  std::vector<glm::quat> prev_rot_, fk_rot_;
  LegChain legs_[2];  // left, right (hip = -1: not a chain, no leg IK)
  std::vector<RootFrame> frame_;
  std::vector<unsigned char> started_;
  std::vector<FootLock> locks_;
  IkRefiner refiner_, first_refiner_;
  IkContext ik_ctx_;
  std::vector<IkResult> results_;  // max_batch
  RetargetTiming timing_;
  MlpContext mlp_;
};

}  // namespace upe
