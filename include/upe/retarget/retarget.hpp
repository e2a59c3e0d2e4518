// Per-frame retargeting between skeletons with modules: source FK ->
// normalise -> to_anchor -> encoder -> latent; latent + target offsets ->
// pose decoder -> from_anchor -> neural IK -> optional gradient refiner ->
// target local rotations, with scaled root motion and foot contacts.
//
// Models (CoreModel, TopologyModel) are immutable and shared; a RetargetContext
// serves up to max_batch characters. create() allocates; encode / decode /
// retarget never allocate and never throw.
// Contract: training/MODULE_CONTRACT.md sections 0.2, 2 and 3
// Pipeline and root-motion scaling: docs/RUNTIME.md, "retarget/retarget.hpp".
#pragma once

#include <chrono>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/ik/ik_refiner.hpp"
#include "upe/ik/leg_ik.hpp"
#include "upe/motion.hpp"
#include "upe/retarget/foot_lock.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/model.hpp"
#include "upe/retarget/normalise.hpp"
#include "upe/rotation.hpp"

namespace upe {

struct RetargetOptions {
  bool refine = true;                      // run the gradient IK refiner after the IK network
  IkSettings ik = retarget_ik_settings();  // refiner settings (root translation is never solved)
  std::vector<float> ik_weights;           // empty: all joints 1; else target joint_count weights
  std::vector<IkJointLimit> ik_limits;     // empty: none; else target joint_count limits
  // Warm start the refiner from the character's previous refined frame
  // instead of the IK network's prediction (the network output is still used
  // on a first frame and after reset()).
  bool warm_start = false;
  // root_scale for decode-only contexts (no source module); with a source
  // module it is target root_height / source root_height unless this is > 0.
  float root_scale = 0.0f;
  bool measure_timing = false;  // fill RetargetContext::timing() (steady_clock, microseconds)
  // Run the per-skeleton networks at the module's own size: a character of the
  // module's topology but another overall size (root height ratio k to the
  // module's topology.root_height_m) has its normalised pose divided by k before
  // f, its anchor offsets and IK offsets divided by k, and g's joints multiplied
  // by k, so the networks see the sizes they were trained on (proportions other
  // than size still reach the decoder). k = 1 for the module's own SKEL.
  bool normalise_size = true;
  // Foot contacts. The feet (ankles and toe bases) of both skeletons are found
  // by name (joint_map.hpp); a side without them gets no contacts. encode
  // marks a source foot joint planted (RootMotion::contacts) while it is within
  // contact_height of the lowest height it has had in the clip and moves
  // slower than contact_speed horizontally (both x the source's size relative
  // to its module); decode (with the refiner on) pins a planted target foot
  // where it was when the contact began (the refiner's target for that joint)
  // and eases it back onto the network's prediction over
  // contact_release_frames after the contact ends. With ik_weights empty the
  // feet get weight foot_weight in the refiner (other joints 1).
  bool foot_contacts = true;
  float contact_height = 0.04f;    // metres
  float contact_speed = 0.35f;     // metres per second
  double frame_time = 1.0 / 30.0;  // seconds per frame of the clip (for the speed)
  int contact_release_frames = 6;
  float contact_leash = 0.3f;  // x the target's root height: furthest a pin pulls a foot from the prediction
  float foot_weight = 10.0f;
  // After the refiner, analytic two-bone IK (ik/leg_ik.hpp) puts each planted
  // ankle exactly on its pin and aims the foot at a planted toe: the refiner
  // alone leaves the pins off by the residual of the rest of the body, which
  // adds up to slide over a contact.
  bool leg_ik = true;
};

// Microseconds of the last call, summed over the batch.
struct RetargetTiming {
  double fk_normalise = 0, f = 0, encoder = 0, pose_decoder = 0, g = 0, ik_net = 0, refine = 0, root = 0;
  [[nodiscard]] double total() const { return fk_normalise + f + encoder + pose_decoder + g + ik_net + refine + root; }
  RetargetTiming& operator+=(const RetargetTiming& o) {
    fk_normalise += o.fk_normalise;
    f += o.f;
    encoder += o.encoder;
    pose_decoder += o.pose_decoder;
    g += o.g;
    ik_net += o.ik_net;
    refine += o.refine;
    root += o.root;
    return *this;
  }
};

class RetargetContext {
 public:
  // source: the module poses are read with (nullptr: decode only). target:
  // the module poses are written with (nullptr: encode only).
  // source_skeleton / target_skeleton: the characters' own skeletons, same
  // joints and parents as the module's SKEL, own rest offsets (proportions);
  // nullptr: the module's SKEL. target_anchor_offsets: the target proportions
  // for the pose decoder (156 floats; empty: the target module's).
  [[nodiscard]] static Status create(const CoreModel& core, const TopologyModel* source, const TopologyModel* target,
                                     int max_batch, const RetargetOptions& options, RetargetContext& out,
                                     const Skeleton* source_skeleton = nullptr,
                                     const Skeleton* target_skeleton = nullptr,
                                     Span<const float> target_anchor_offsets = {}) {
    if (max_batch < 1 || max_batch > 65536)
      return Status::error(ErrorCode::invalid_argument, "RetargetContext: max_batch %d is not in 1..65536", max_batch);
    if (source == nullptr && target == nullptr)
      return Status::error(ErrorCode::invalid_argument, "RetargetContext: neither a source nor a target module");
    for (const TopologyModel* m : {source, target})
      if (m != nullptr && m->core_id() != core.core_id())
        return Status::error(ErrorCode::incompatible_model,
                             "module '%s' was trained against core 0x%016llx, the core is 0x%016llx", m->name().c_str(),
                             static_cast<unsigned long long>(m->core_id()),
                             static_cast<unsigned long long>(core.core_id()));
    if (options.foot_contacts &&
        (!(options.frame_time > 0.0) || options.contact_release_frames < 0 || !(options.foot_weight > 0.0f)))
      return Status::error(ErrorCode::invalid_argument,
                           "RetargetContext: foot contacts need frame_time > 0, contact_release_frames >= 0 and "
                           "foot_weight > 0");
    RetargetContext c;
    c.core_ = &core;
    c.src_ = source;
    c.tgt_ = target;
    c.max_batch_ = max_batch;
    c.options_ = options;
    const std::size_t B = static_cast<std::size_t>(max_batch);
    int width = core.max_padded_width();
    std::size_t in_scratch = static_cast<std::size_t>(kAnchorPose + core.latent_size());
    if (source != nullptr) {
      c.src_skel_ = source_skeleton != nullptr ? *source_skeleton : source->skeleton();
      UPE_TRY(check_same_topology(source->skeleton(), c.src_skel_, "source"));
      width = std::max(width, source->max_padded_width());
      c.js_ = static_cast<std::size_t>(source->joint_count());
      in_scratch = std::max(in_scratch, 3 * c.js_);
      c.src_world_.resize(B * c.js_);
      c.q_src_.resize(B * 3 * c.js_);
      c.src_prev_.resize(B);
      c.src_started_.assign(B, 0);
      if (options.foot_contacts) {
        LegChain unused[2];
        find_feet(c.src_skel_, c.src_feet_, unused);
        c.src_foot_prev_.assign(B * kFeet, glm::vec3(0.0f));
        c.src_foot_floor_.assign(B * kFeet, 0.0f);
      }
    }
    c.anchor_.resize(B * kAnchorPose);
    c.motion_rows_.resize(B);
    c.frame_rows_.resize(B);
    c.latent_.resize(B * static_cast<std::size_t>(core.latent_size()));
    if (target != nullptr) {
      c.tgt_skel_ = target_skeleton != nullptr ? *target_skeleton : target->skeleton();
      UPE_TRY(check_same_topology(target->skeleton(), c.tgt_skel_, "target"));
      width = std::max(width, target->max_padded_width());
      c.jt_ = static_cast<std::size_t>(target->joint_count());
      in_scratch = std::max(in_scratch, 6 * c.jt_);
      in_scratch = std::max(in_scratch, static_cast<std::size_t>(core.z_dim() + core.proj_dim()));
      c.dec_in_.resize(B * static_cast<std::size_t>(core.z_dim() + core.proj_dim()));
      c.q_tgt_.resize(B * 3 * c.jt_);
      c.ik_in_.resize(B * 6 * c.jt_);
      c.r6_.resize(B * 6 * c.jt_);
      c.targets_.resize(c.jt_);
      c.fk_pos_.resize(c.jt_);
      c.prev_solution_.resize(B * c.jt_);
      c.tgt_frame_.resize(B);
      c.tgt_started_.assign(B, 0);
      c.ik_results_.assign(B, IkResult());
      // Root heights of the characters themselves (the module's value for its own SKEL).
      const float th =
          target_skeleton != nullptr ? rest_root_height(c.tgt_skel_, target->root()) : target->root_height();
      const float sh = source == nullptr            ? 0.0f
                       : source_skeleton != nullptr ? rest_root_height(c.src_skel_, source->root())
                                                    : source->root_height();
      c.root_scale_ = options.root_scale > 0.0f ? options.root_scale : (sh > 0.0f && th > 0.0f) ? th / sh : 1.0f;
      c.target_root_height_ = th;
      c.tgt_size_ = options.normalise_size && th > 0.0f ? th / target->root_height() : 1.0f;
      const float inv = 1.0f / c.tgt_size_;
      c.ik_offsets_.resize(3 * c.jt_);
      for (std::size_t j = 0; j < c.jt_; ++j)
        for (int k = 0; k < 3; ++k)
          c.ik_offsets_[3 * j + k] = j == 0 ? 0.0f : c.tgt_skel_.rest_translations[j][k] * inv;
      IkSettings ik = options.ik;
      ik.solve_root_translation = false;
      std::vector<float> weights = options.ik_weights;
      if (options.foot_contacts) {
        find_feet(c.tgt_skel_, c.tgt_feet_, c.tgt_legs_);
        c.fk_rot_.resize(c.jt_);
        c.lock_state_.assign(B * kFeet, FootLock());
        if (weights.empty()) {
          weights.assign(c.jt_, 1.0f);
          for (int j : c.tgt_feet_)
            if (j >= 0) weights[static_cast<std::size_t>(j)] = options.foot_weight;
        }
      }
      UPE_TRY(IkRefiner::create(c.tgt_skel_, ik, weights, options.ik_limits, c.refiner_));
      UPE_TRY(IkContext::create(c.refiner_, c.ik_ctx_));
      // Target proportions -> offset_proj, once (at the module's size, see normalise_size).
      std::vector<float> offsets(target->anchor_offsets().begin(), target->anchor_offsets().end());
      if (!target_anchor_offsets.empty()) {
        if (target_anchor_offsets.size() != static_cast<std::size_t>(kAnchorPose))
          return Status::error(ErrorCode::size_mismatch,
                               "RetargetContext: target anchor offsets hold %zu floats, need %d",
                               target_anchor_offsets.size(), kAnchorPose);
        offsets.assign(target_anchor_offsets.begin(), target_anchor_offsets.end());
        for (float& v : offsets) v *= inv;
      }
      c.proj_target_.resize(static_cast<std::size_t>(core.proj_dim()));
      MlpContext tmp;
      UPE_TRY(MlpContext::create_for_width(core.max_padded_width(), 1, tmp));
      std::vector<float> scratch(static_cast<std::size_t>(kAnchorPose));
      UPE_TRY(core.offset_proj().run(tmp, offsets, c.proj_target_, scratch));
    }
    if (source != nullptr) {
      c.source_root_height_ =
          source_skeleton != nullptr ? rest_root_height(c.src_skel_, source->root()) : source->root_height();
      c.src_size_ =
          options.normalise_size && c.source_root_height_ > 0.0f ? c.source_root_height_ / source->root_height() : 1.0f;
    }
    c.scratch_.resize(B * in_scratch);
    UPE_TRY(MlpContext::create_for_width(width, max_batch, c.mlp_));
    out = std::move(c);
    return Status::ok();
  }

  [[nodiscard]] int max_batch() const { return max_batch_; }
  [[nodiscard]] int latent_size() const { return core_ != nullptr ? core_->latent_size() : 0; }
  [[nodiscard]] float root_scale() const { return root_scale_; }
  // Root motion scale for decode (> 0): e.g. target_root_height() / the root
  // height a latent sequence was encoded at (decode-only contexts).
  [[nodiscard]] Status set_root_scale(float s) {
    if (!(s > 0.0f) || !std::isfinite(s))
      return Status::error(ErrorCode::invalid_argument, "set_root_scale: %g is not a positive finite scale",
                           static_cast<double>(s));
    root_scale_ = s;
    return Status::ok();
  }
  // Rest root heights (metres, root above the lowest rest joint) of the
  // characters given to create() (0 when the context has no such module).
  [[nodiscard]] float source_root_height() const { return source_root_height_; }
  [[nodiscard]] float target_root_height() const { return target_root_height_; }
  [[nodiscard]] bool has_source() const { return src_ != nullptr; }
  [[nodiscard]] bool has_target() const { return tgt_ != nullptr; }
  [[nodiscard]] const CoreModel* core() const { return core_; }
  [[nodiscard]] const Skeleton& source_skeleton() const { return src_skel_; }
  [[nodiscard]] const Skeleton& target_skeleton() const { return tgt_skel_; }
  [[nodiscard]] const RetargetTiming& timing() const { return timing_; }
  // Refiner results of the last decode (or solve_ik), per character in
  // 0..max_batch()-1 (valid when refine is on). The checked form: invalid_argument
  // for a character out of range or a context without a target.
  [[nodiscard]] Status ik_result(int character, IkResult& out) const {
    if (character < 0 || static_cast<std::size_t>(character) >= ik_results_.size())
      return Status::error(ErrorCode::invalid_argument, "ik_result: character %d is not in 0..%zu", character,
                           ik_results_.size() == 0 ? std::size_t{0} : ik_results_.size() - 1);
    out = ik_results_[static_cast<std::size_t>(character)];
    return Status::ok();
  }
  // The same, unchecked form: out of range gives an empty result (iterations 0,
  // errors 0, not converged), never another character's.
  [[nodiscard]] const IkResult& ik_result(int character) const {
    static const IkResult kNone{};
    return character >= 0 && static_cast<std::size_t>(character) < ik_results_.size()
               ? ik_results_[static_cast<std::size_t>(character)]
               : kNone;
  }
  // The normalised target joints g_T predicted for character b in the last
  // decode (jt * 3 floats); empty for b out of 0..max_batch()-1 or without a target.
  [[nodiscard]] Span<const float> predicted_target_joints(int b) const {
    if (b < 0 || b >= max_batch_ || jt_ == 0) return {};
    return Span<const float>(q_tgt_.data() + static_cast<std::size_t>(b) * 3 * jt_, 3 * jt_);
  }

  // A new clip: every character's next frame is a first frame.
  void reset() {
    for (auto& s : src_started_) s = 0;
    for (auto& s : tgt_started_) s = 0;
  }

  // Source local rotations (batch * source joints) and root translations
  // (batch) -> latents (batch * latent_size) and root-motion rows (batch).
  // starts (optional, batch): each character's root frame this frame
  // (absolute), which decode needs for a character's first frame.
  [[nodiscard]] Status encode(Span<const glm::quat> local_rotations, Span<const glm::vec3> root_translations,
                              Span<float> latents, Span<RootMotion> motion, int batch = 1,
                              Span<RootFrame> frames = {}) {
    UPE_TRY(check_batch(batch, src_ != nullptr, "encode"));
    const std::size_t B = static_cast<std::size_t>(batch);
    if (local_rotations.size() != B * js_ || root_translations.size() != B)
      return Status::error(ErrorCode::size_mismatch,
                           "encode: %zu rotations and %zu root translations for %d characters x %zu joints",
                           local_rotations.size(), root_translations.size(), batch, js_);
    const auto t0 = now();
    FkJob fk{&src_skel_, batch, local_rotations, root_translations, {}, Span<glm::vec3>(src_world_.data(), B * js_),
             {}};
    UPE_TRY(fk.run());
    timing_ = RetargetTiming();
    timing_.fk_normalise += since(t0);
    return encode_world(Span<const glm::vec3>(src_world_.data(), B * js_), latents, motion, batch, frames, true);
  }

  // The same from world joint positions (batch * source joints).
  [[nodiscard]] Status encode_positions(Span<const glm::vec3> world_joints, Span<float> latents,
                                        Span<RootMotion> motion, int batch = 1, Span<RootFrame> frames = {}) {
    UPE_TRY(check_batch(batch, src_ != nullptr, "encode_positions"));
    timing_ = RetargetTiming();
    return encode_world(world_joints, latents, motion, batch, frames, false);
  }

  // Latents (batch * latent_size; z is used, z_o ignored: the target's
  // proportions replace the source's) and root-motion rows (batch, source
  // units: scaled here) -> target local rotations (batch * target joints) and
  // root translations (batch). starts: needed only for characters whose
  // target track has not started (first frame, after reset()): the source's
  // root frame that frame (encode writes it), scaled here; absent, such a
  // character starts at the origin facing +Z.
  [[nodiscard]] Status decode(Span<const float> latents, Span<const RootMotion> motion, Span<glm::quat> local_rotations,
                              Span<glm::vec3> root_translations, int batch = 1, Span<const RootFrame> starts = {}) {
    UPE_TRY(check_batch(batch, tgt_ != nullptr, "decode"));
    const std::size_t B = static_cast<std::size_t>(batch);
    const std::size_t L = static_cast<std::size_t>(core_->latent_size());
    const std::size_t Z = static_cast<std::size_t>(core_->z_dim());
    const std::size_t P = static_cast<std::size_t>(core_->proj_dim());
    if (latents.size() != B * L || motion.size() != B || local_rotations.size() != B * jt_ ||
        root_translations.size() != B || (!starts.empty() && starts.size() != B))
      return Status::error(ErrorCode::size_mismatch,
                           "decode: spans do not match %d characters (latent %zu, %zu target joints)", batch, L, jt_);
    timing_ = RetargetTiming();  // this call's (retarget() puts the encode stages back)
    auto t = now();
    for (std::size_t b = 0; b < B; ++b) {
      float* row = dec_in_.data() + b * (Z + P);
      for (std::size_t i = 0; i < Z; ++i) row[i] = latents[b * L + i];
      for (std::size_t i = 0; i < P; ++i) row[Z + i] = proj_target_[i];
    }
    UPE_TRY(core_->pose_decoder().run(mlp_, Span<const float>(dec_in_.data(), B * (Z + P)),
                                      Span<float>(anchor_.data(), B * kAnchorPose), scratch_, batch));
    timing_.pose_decoder += since(t);
    t = now();
    UPE_TRY(tgt_->from_anchor().run(mlp_, Span<const float>(anchor_.data(), B * kAnchorPose),
                                    Span<float>(q_tgt_.data(), B * 3 * jt_), scratch_, batch));
    if (tgt_size_ != 1.0f)
      for (std::size_t i = 0; i < B * 3 * jt_; ++i) q_tgt_[i] *= tgt_size_;
    timing_.g += since(t);
    t = now();
    UPE_TRY(run_ik_net(batch));
    timing_.ik_net += since(t);
    // Root frame, contacts, rotations, refiner: per character.
    for (std::size_t b = 0; b < B; ++b) {
      t = now();
      // Root motion, scaled, in the target's track.
      RootMotion m = motion[b];
      m.dx *= root_scale_;
      m.dz *= root_scale_;
      m.h *= root_scale_;
      RootFrame f;
      if (!tgt_started_[b]) {
        RootFrame s = starts.empty() ? RootFrame() : starts[b];
        s.root *= static_cast<double>(root_scale_);
        f = advance_root(s, m, true);
        if (!lock_state_.empty())
          for (std::size_t k = 0; k < kFeet; ++k) lock_state_[b * kFeet + k] = FootLock();
      } else {
        f = advance_root(tgt_frame_[b], m, false);
      }
      tgt_frame_[b] = f;
      timing_.root += since(t);
      t = now();
      glm::quat* R = local_rotations.data() + b * jt_;
      tgt_->local_rotations_from_6d(r6_.data() + b * 6 * jt_, R);
      const float* q = q_tgt_.data() + b * 3 * jt_;
      glm::vec3 root0(0.0f);
      if (tgt_->root() != 0) root0 = glm::vec3(q[0], q[1], q[2]);
      if (options_.refine) {
        for (std::size_t j = 0; j < jt_; ++j) targets_[j] = glm::vec3(q[3 * j], q[3 * j + 1], q[3 * j + 2]);
        uint32_t planted = 0;
        if (!lock_state_.empty()) planted = apply_foot_locks(b, f, m.contacts);
        if (options_.warm_start && tgt_started_[b])
          for (std::size_t j = 0; j < jt_; ++j) R[j] = prev_solution_[b * jt_ + j];
        IkResult res;
        UPE_TRY(refiner_.run(ik_ctx_, targets_, Span<glm::quat>(R, jt_), root0, &res));
        ik_results_[b] = res;
        // The warm start keeps the refiner's solution; leg IK is applied on top each frame.
        for (std::size_t j = 0; j < jt_; ++j) prev_solution_[b * jt_ + j] = R[j];
        if (options_.leg_ik && planted != 0) UPE_TRY(pin_legs(R, root0, planted));
      }
      tgt_started_[b] = 1;
      timing_.refine += since(t);
      t = now();
      // Joint 0: the root joint r sits at the track's root position.
      glm::vec3 joint0_normalised = root0;
      if (tgt_->root() != 0) {
        FkJob fk{&tgt_skel_, 1, Span<const glm::quat>(R, jt_), Span<const glm::vec3>(&root0, 1), {}, fk_pos_, {}};
        UPE_TRY(fk.run());
        joint0_normalised = root0 - fk_pos_[static_cast<std::size_t>(tgt_->root())];
      }
      R[0] = glm::normalize(quat_y(f.theta) * R[0]);
      root_translations[b] = denormalise_point(f, joint0_normalised);
      timing_.root += since(t);
    }
    return Status::ok();
  }

  // encode + decode in one call (source pose -> target pose).
  [[nodiscard]] Status retarget(Span<const glm::quat> source_rotations, Span<const glm::vec3> source_roots,
                                Span<glm::quat> target_rotations, Span<glm::vec3> target_roots, int batch = 1) {
    UPE_TRY(check_batch(batch, src_ != nullptr && tgt_ != nullptr, "retarget"));
    const std::size_t B = static_cast<std::size_t>(batch);
    const std::size_t L = static_cast<std::size_t>(core_->latent_size());
    RootMotion* motion = motion_rows_.data();
    RootFrame* frames = frame_rows_.data();
    UPE_TRY(encode(source_rotations, source_roots, Span<float>(latent_.data(), B * L), Span<RootMotion>(motion, B),
                   batch, Span<RootFrame>(frames, B)));
    const RetargetTiming enc = timing_;
    UPE_TRY(decode(Span<const float>(latent_.data(), B * L), Span<const RootMotion>(motion, B), target_rotations,
                   target_roots, batch, Span<const RootFrame>(frames, B)));
    timing_.fk_normalise = enc.fk_normalise;
    timing_.f = enc.f;
    timing_.encoder = enc.encoder;
    return Status::ok();
  }

  // Just the IK network (+ refiner) on given normalised target joints
  // (batch * joints * 3 floats): the neural-IK evaluation path. Rotations
  // out in the normalised frame, root joint at the origin (r = 0).
  [[nodiscard]] Status solve_ik(Span<const float> normalised_joints, Span<glm::quat> local_rotations, bool refine,
                                int batch = 1) {
    UPE_TRY(check_batch(batch, tgt_ != nullptr, "solve_ik"));
    const std::size_t B = static_cast<std::size_t>(batch);
    if (normalised_joints.size() != B * 3 * jt_ || local_rotations.size() != B * jt_)
      return Status::error(ErrorCode::size_mismatch, "solve_ik: spans do not match %d x %zu joints", batch, jt_);
    for (std::size_t i = 0; i < B * 3 * jt_; ++i) q_tgt_[i] = normalised_joints[i];
    timing_ = RetargetTiming();
    auto t = now();
    UPE_TRY(run_ik_net(batch));
    timing_.ik_net += since(t);
    t = now();
    for (std::size_t b = 0; b < B; ++b) {
      glm::quat* R = local_rotations.data() + b * jt_;
      tgt_->local_rotations_from_6d(r6_.data() + b * 6 * jt_, R);
      if (!refine) continue;
      const float* q = normalised_joints.data() + b * 3 * jt_;
      for (std::size_t j = 0; j < jt_; ++j) targets_[j] = glm::vec3(q[3 * j], q[3 * j + 1], q[3 * j + 2]);
      glm::vec3 root0 = tgt_->root() != 0 ? targets_[0] : glm::vec3(0.0f);
      IkResult res;
      UPE_TRY(refiner_.run(ik_ctx_, targets_, Span<glm::quat>(R, jt_), root0, &res));
      ik_results_[b] = res;
    }
    timing_.refine += since(t);
    return Status::ok();
  }

 private:
  using Clock = std::chrono::steady_clock;
  [[nodiscard]] Clock::time_point now() const { return options_.measure_timing ? Clock::now() : Clock::time_point(); }
  [[nodiscard]] double since(Clock::time_point t) const {
    return options_.measure_timing ? std::chrono::duration<double, std::micro>(Clock::now() - t).count() : 0.0;
  }

  // topology.root_height_m for any skeleton: the root's rest height above the lowest rest joint.
  [[nodiscard]] static float rest_root_height(const Skeleton& s, int root) {
    std::vector<glm::vec3> p(static_cast<std::size_t>(s.joint_count()));
    FkJob fk{&s, 1, s.rest_rotations, {}, {}, p, {}};
    if (!fk.run().is_ok()) return 0.0f;
    float lo = p[0].y;
    for (const glm::vec3& v : p) lo = std::min(lo, v.y);
    return p[static_cast<std::size_t>(root)].y - lo;
  }

  [[nodiscard]] static Status check_same_topology(const Skeleton& module, const Skeleton& given, const char* what) {
    UPE_TRY(validate_skeleton(given));
    if (given.joint_count() != module.joint_count() || given.parents != module.parents)
      return Status::error(ErrorCode::incompatible_model,
                           "%s skeleton (%d joints) does not have the module's topology (%d joints, same parents)",
                           what, given.joint_count(), module.joint_count());
    return Status::ok();
  }

  [[nodiscard]] Status check_batch(int batch, bool has_module, const char* what) const {
    if (core_ == nullptr) return Status::error(ErrorCode::invalid_argument, "%s: context not created", what);
    if (!has_module)
      return Status::error(ErrorCode::invalid_argument, "%s: the context has no %s module", what,
                           tgt_ == nullptr ? "target" : "source");
    if (batch < 1 || batch > max_batch_)
      return Status::error(ErrorCode::size_mismatch, "%s: batch %d, the context holds 1..%d characters", what, batch,
                           max_batch_);
    return Status::ok();
  }

  [[nodiscard]] Status encode_world(Span<const glm::vec3> world, Span<float> latents, Span<RootMotion> motion,
                                    int batch, Span<RootFrame> frames, bool timed_fk) {
    const std::size_t B = static_cast<std::size_t>(batch);
    const std::size_t L = static_cast<std::size_t>(core_->latent_size());
    if (world.size() != B * js_ || latents.size() != B * L || motion.size() != B ||
        (!frames.empty() && frames.size() != B))
      return Status::error(ErrorCode::size_mismatch,
                           "encode: spans do not match %d characters (%zu source joints, latent %zu)", batch, js_, L);
    auto t = now();
    for (std::size_t b = 0; b < B; ++b) {
      RootFrame fr;
      UPE_TRY(normalise_pose(world.subspan(b * js_, js_), src_->root(), src_->left_hip(), src_->right_hip(),
                             Span<float>(q_src_.data() + b * 3 * js_, 3 * js_), fr));
      motion[b] = root_motion(src_started_[b] ? &src_prev_[b] : nullptr, fr);
      if (options_.foot_contacts) motion[b].contacts = detect_contacts(world.subspan(b * js_, js_), b);
      src_prev_[b] = fr;
      src_started_[b] = 1;
      if (!frames.empty()) frames[b] = fr;
    }
    const double tn = since(t);
    if (timed_fk)
      timing_.fk_normalise += tn;
    else
      timing_.fk_normalise = tn;
    if (src_size_ != 1.0f)
      for (std::size_t i = 0; i < B * 3 * js_; ++i) q_src_[i] /= src_size_;
    t = now();
    UPE_TRY(src_->to_anchor().run(mlp_, Span<const float>(q_src_.data(), B * 3 * js_),
                                  Span<float>(anchor_.data(), B * kAnchorPose), scratch_, batch));
    timing_.f += since(t);
    t = now();
    UPE_TRY(core_->encoder().run(mlp_, Span<const float>(anchor_.data(), B * kAnchorPose), latents, scratch_, batch));
    timing_.encoder += since(t);
    return Status::ok();
  }

  [[nodiscard]] Status run_ik_net(int batch) {
    const std::size_t B = static_cast<std::size_t>(batch);
    for (std::size_t b = 0; b < B; ++b) {
      float* row = ik_in_.data() + b * 6 * jt_;
      const float* q = q_tgt_.data() + b * 3 * jt_;
      const float inv = 1.0f / tgt_size_;
      for (std::size_t i = 0; i < 3 * jt_; ++i) row[i] = q[i] * inv;
      for (std::size_t i = 0; i < 3 * jt_; ++i) row[3 * jt_ + i] = ik_offsets_[i];
    }
    return tgt_->ik().run(mlp_, Span<const float>(ik_in_.data(), B * 6 * jt_), Span<float>(r6_.data(), B * 6 * jt_),
                          scratch_, batch);
  }

  static constexpr std::size_t kFeet = kFootCount;  // left/right ankle, left/right toe base (kAnchorFeet)

  // Feet, and the legs they end (left, right: hip, knee, ankle, toe; a leg
  // that is not a chain in `s` gets hip = -1 and no leg IK).
  static void find_feet(const Skeleton& s, int (&feet)[kFeet], LegChain (&legs)[2]) {
    JointMap m;
    for (int& f : feet) f = -1;
    legs[0] = legs[1] = LegChain();
    if (!map_joints_by_name(s, {}, m).is_ok()) return;
    for (std::size_t k = 0; k < kFeet; ++k) feet[k] = m[kAnchorFeet[k]];
    legs_from_map(s, m, legs);
  }

  // Planted feet (bits of apply_foot_locks) onto their pins, after the refiner.
  [[nodiscard]] Status pin_legs(glm::quat* R, const glm::vec3& root0, uint32_t planted) {
    for (int side = 0; side < 2; ++side) {
      const LegChain& c = tgt_legs_[side];
      const bool ankle = (planted & (1u << side)) != 0, toe = c.toe >= 0 && (planted & (1u << (2 + side))) != 0;
      if (c.hip < 0 || (!ankle && !toe)) continue;
      glm::vec3 ankle_target = targets_[static_cast<std::size_t>(c.ankle)];
      if (!ankle) {  // only the toe is down (heel lifting): move the ankle with it
        FkJob fk{&tgt_skel_, 1, Span<const glm::quat>(R, jt_), Span<const glm::vec3>(&root0, 1), {}, fk_pos_, {}};
        UPE_TRY(fk.run());
        ankle_target = fk_pos_[static_cast<std::size_t>(c.ankle)] + targets_[static_cast<std::size_t>(c.toe)] -
                       fk_pos_[static_cast<std::size_t>(c.toe)];
      }
      UPE_TRY(solve_leg(tgt_skel_, c, ankle_target, toe ? &targets_[static_cast<std::size_t>(c.toe)] : nullptr, root0,
                        Span<glm::quat>(R, jt_), fk_pos_, fk_rot_));
    }
    return Status::ok();
  }

  // Source side: planted-foot bits of character b this frame (world joints of b).
  [[nodiscard]] uint32_t detect_contacts(Span<const glm::vec3> world, std::size_t b) {
    uint32_t bits = 0;
    const float h = options_.contact_height * src_size_;
    const double v = static_cast<double>(options_.contact_speed * src_size_);
    for (std::size_t k = 0; k < kFeet; ++k) {
      const int j = src_feet_[k];
      if (j < 0) continue;
      const glm::vec3 p = world[static_cast<std::size_t>(j)];
      glm::vec3& prev = src_foot_prev_[b * kFeet + k];
      float& floor = src_foot_floor_[b * kFeet + k];
      if (!src_started_[b]) {
        prev = p;
        floor = p.y;
      }
      floor = std::min(floor, p.y);
      const double speed = std::hypot(double(p.x - prev.x), double(p.z - prev.z)) / options_.frame_time;
      if (p.y - floor < h && speed < v) bits |= 1u << k;
      prev = p;
    }
    return bits;
  }

  // Target side: moves the refiner targets of planted feet onto their locks.
  // targets_ hold the normalised-frame targets of character b, f its root frame.
  // Returns the bits of the feet that are planted (pinned) this frame.
  [[nodiscard]] uint32_t apply_foot_locks(std::size_t b, const RootFrame& f, uint32_t bits) {
    uint32_t planted = 0;
    const glm::vec3 shift = tgt_->root() != 0 ? targets_[static_cast<std::size_t>(tgt_->root())] : glm::vec3(0.0f);
    const int n = options_.contact_release_frames;
    for (std::size_t k = 0; k < kFeet; ++k) {
      const int j = tgt_feet_[k];
      if (j < 0) continue;
      FootLock& L = lock_state_[b * kFeet + k];
      const glm::vec3 predicted = denormalise_point(f, targets_[static_cast<std::size_t>(j)] - shift);
      const glm::vec3 want =
          foot_lock_step(L, predicted, (bits & (1u << k)) != 0, n, options_.contact_leash * target_root_height_);
      targets_[static_cast<std::size_t>(j)] = glm::vec3(rotate_y(-f.theta, glm::dvec3(want) - f.root)) + shift;
      if (L.locked) planted |= 1u << k;
    }
    return planted;
  }

  const CoreModel* core_ = nullptr;
  const TopologyModel* src_ = nullptr;
  const TopologyModel* tgt_ = nullptr;
  int max_batch_ = 0;
  RetargetOptions options_;
  Skeleton src_skel_, tgt_skel_;
  std::size_t js_ = 0, jt_ = 0;
  float root_scale_ = 1.0f;
  float source_root_height_ = 0.0f, target_root_height_ = 0.0f;
  float src_size_ = 1.0f, tgt_size_ = 1.0f;  // character size / module size (normalise_size)
  int src_feet_[kFeet] = {-1, -1, -1, -1}, tgt_feet_[kFeet] = {-1, -1, -1, -1};
  LegChain tgt_legs_[2];
  std::vector<glm::vec3> src_foot_prev_;
  std::vector<float> src_foot_floor_;
  std::vector<FootLock> lock_state_;
  MlpContext mlp_;
  std::vector<float> scratch_, q_src_, anchor_, latent_, dec_in_, q_tgt_, ik_in_, r6_, ik_offsets_, proj_target_;
  std::vector<glm::vec3> src_world_, targets_, fk_pos_;
  std::vector<glm::quat> fk_rot_;  // leg IK scratch
  std::vector<glm::quat> prev_solution_;
  std::vector<RootFrame> src_prev_, tgt_frame_;
  std::vector<unsigned char> src_started_, tgt_started_;
  IkRefiner refiner_;
  IkContext ik_ctx_;
  std::vector<IkResult> ik_results_;  // max_batch, with a target
  RetargetTiming timing_;
  std::vector<RootMotion> motion_rows_;  // retarget(): encode -> decode rows
  std::vector<RootFrame> frame_rows_;
};

}  // namespace upe
