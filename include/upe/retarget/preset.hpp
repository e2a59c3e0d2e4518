// Presets: encoding a skeleton that has no module of its own. Its joints are
// mapped to a preset's anchor joints by name (joint_map.hpp), the preset's
// to_anchor network turns the pseudo-hip normalised subset into the anchor
// pose, and the core's encoder gives the latent. Decoding such a skeleton goes
// through MappedTargetContext (presets hold only this direction).
//
// Models are immutable and shared; a PresetEncodeContext is per group of up to
// max_batch characters of one skeleton. create() allocates; encode /
// encode_positions neither allocate nor throw.
// Contract: training/MODULE_CONTRACT.md section 5
// Pseudo-hip, filled-in joints: docs/RUNTIME.md, "retarget/preset.hpp".
#pragma once

#include <chrono>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/fk.hpp"
#include "upe/retarget/joint_map.hpp"
#include "upe/retarget/model.hpp"
#include "upe/retarget/normalise.hpp"
#include "upe/retarget/retarget.hpp"

namespace upe {

class PresetModel {
 public:
  [[nodiscard]] static Status load(const WeightsFile& f, const CoreModel& core, PresetModel& out,
                                   const WeightLoadOptions& options = {}) {
    UPE_TRY(detail::expect_kind(f, "preset", "preset module"));
    UPE_TRY(detail::expect_core(f, core.core_id(), "preset"));
    PresetModel p;
    p.name_ = std::string(f.skeleton_name());
    p.core_id_ = f.core_id();
    if (!f.has_value("preset.joints"))
      return Status::error(ErrorCode::missing_tensor, "preset '%s' has no key/value 'preset.joints'", p.name_.c_str());
    const std::string_view list = f.value("preset.joints");
    std::size_t pos = 0;
    while (pos <= list.size()) {
      const std::size_t c = list.find(',', pos);
      const std::string_view n = list.substr(pos, c == std::string_view::npos ? std::string_view::npos : c - pos);
      const int a = anchor_joint_index(n);
      if (a < 0)
        return Status::error(ErrorCode::unknown_joint, "preset '%s': '%.*s' is not an anchor joint", p.name_.c_str(),
                             static_cast<int>(n.size()), n.data());
      p.anchor_.push_back(a);
      if (c == std::string_view::npos) break;
      pos = c + 1;
    }
    using A = AnchorJoint;  // pelvis, hips, shoulders: the pseudo-hip needs them
    for (A need_j : {A::pelvis, A::left_hip, A::right_hip, A::left_shoulder, A::right_shoulder}) {
      const int need = anchor_index(need_j);
      bool found = false;
      for (int a : p.anchor_) found = found || a == need;
      if (!found)
        return Status::error(ErrorCode::unknown_joint, "preset '%s' lacks %s", p.name_.c_str(),
                             kAnchorJointNames[need]);
    }
    UPE_TRY(NormalisedMlp::load(f, "f", p.to_anchor_, options));
    UPE_TRY(detail::expect_shape(p.to_anchor_, 3 * static_cast<int>(p.anchor_.size()), kAnchorPose));
    out = std::move(p);
    return Status::ok();
  }
  [[nodiscard]] static Status load_file(const char* path, const CoreModel& core, PresetModel& out,
                                        const WeightLoadOptions& options = {}) {
    return detail::load_from_file(path, [&](const WeightsFile& f) { return load(f, core, out, options); });
  }
  [[nodiscard]] const std::string& name() const { return name_; }
  [[nodiscard]] uint64_t core_id() const { return core_id_; }
  // The preset's joints as anchor joint indices, in input order.
  [[nodiscard]] const std::vector<int>& anchor_joints() const { return anchor_; }
  [[nodiscard]] const NormalisedMlp& to_anchor() const { return to_anchor_; }  // file net "f"
  // How many of this preset's joints `map` maps (the others are filled in, see PresetEncodeContext).
  [[nodiscard]] int mapped(const JointMap& map) const {
    int n = 0;
    for (int a : anchor_) n += map.joint[a] >= 0;
    return n;
  }

 private:
  std::string name_;
  uint64_t core_id_ = 0;
  std::vector<int> anchor_;
  NormalisedMlp to_anchor_;
};

class PresetEncodeContext {
 public:
  [[nodiscard]] static Status create(const CoreModel& core, const PresetModel& preset, const Skeleton& source,
                                     const JointMap& map, int max_batch, PresetEncodeContext& out,
                                     bool measure_timing = false) {
    if (preset.core_id() != core.core_id())
      return Status::error(ErrorCode::incompatible_model, "PresetEncodeContext: preset '%s' is for another core",
                           preset.name().c_str());
    if (max_batch < 1 || max_batch > 65536)
      return Status::error(ErrorCode::invalid_argument, "PresetEncodeContext: max_batch %d is not in 1..65536",
                           max_batch);
    UPE_TRY(validate_skeleton(source));
    for (int a = 0; a < kAnchorJointCount; ++a)
      if (anchor_joint_required(a) && (map.joint[a] < 0 || map.joint[a] >= source.joint_count()))
        return Status::error(ErrorCode::unknown_joint, "preset '%s': the map lacks the required joint %s",
                             preset.name().c_str(), kAnchorJointNames[a]);
    if (core.anchor_skeleton().joint_count() != kAnchorJointCount)
      return Status::error(ErrorCode::bad_skeleton, "PresetEncodeContext: the core file has no anchor SKEL");
    PresetEncodeContext c;
    c.core_ = &core;
    c.preset_ = &preset;
    c.skel_ = source;
    c.max_batch_ = max_batch;
    c.timed_ = measure_timing;
    const std::size_t n = preset.anchor_joints().size(), B = static_cast<std::size_t>(max_batch);
    c.n_ = n;
    c.js_ = static_cast<std::size_t>(source.joint_count());
    UPE_TRY(c.plan_fill(core.anchor_skeleton(), source, map));
    for (std::size_t i = 0; i < n; ++i) {
      const int a = preset.anchor_joints()[i];
      c.src_.push_back(map.joint[a]);
      if (a == anchor_index(AnchorJoint::pelvis)) c.ip_ = static_cast<int>(i);
      if (a == anchor_index(AnchorJoint::left_hip)) c.il_ = static_cast<int>(i);
      if (a == anchor_index(AnchorJoint::right_hip)) c.ir_ = static_cast<int>(i);
      if (a == anchor_index(AnchorJoint::left_shoulder)) c.ils_ = static_cast<int>(i);
      if (a == anchor_index(AnchorJoint::right_shoulder)) c.irs_ = static_cast<int>(i);
    }
    c.world_.resize(B * c.js_);
    c.sub_.resize(n);
    c.q_.resize(B * 3 * n);
    c.anchor_.resize(B * kAnchorPose);
    c.scratch_.resize(B * std::max<std::size_t>(3 * n, kAnchorPose));
    c.prev_.resize(B);
    c.started_.assign(B, 0);
    UPE_TRY(MlpContext::create_for_width(std::max(core.max_padded_width(), preset.to_anchor().mlp().max_padded_width()),
                                         max_batch, c.mlp_));
    // Root height: the pseudo pelvis m at rest above the lowest rest joint.
    std::vector<glm::vec3> P(c.js_);
    FkJob fk{&c.skel_, 1, c.skel_.rest_rotations, {}, {}, P, {}};
    UPE_TRY(fk.run());
    float lo = P[0].y;
    for (const glm::vec3& p : P) lo = std::min(lo, p.y);
    const glm::vec3 m = 0.5f * (P[static_cast<std::size_t>(c.src_[static_cast<std::size_t>(c.il_)])] +
                                P[static_cast<std::size_t>(c.src_[static_cast<std::size_t>(c.ir_)])]);
    c.root_height_ = m.y - lo;
    out = std::move(c);
    return Status::ok();
  }

  [[nodiscard]] int latent_size() const { return core_ != nullptr ? core_->latent_size() : 0; }
  [[nodiscard]] float source_root_height() const { return root_height_; }
  [[nodiscard]] const Skeleton& source_skeleton() const { return skel_; }
  [[nodiscard]] bool has_source() const { return core_ != nullptr; }
  [[nodiscard]] const CoreModel* core() const { return core_; }
  [[nodiscard]] const RetargetTiming& timing() const { return timing_; }
  void reset() {
    for (auto& s : started_) s = 0;
  }

  // Local rotations (batch * joints) and joint-0 translations (batch) of the source.
  [[nodiscard]] Status encode(Span<const glm::quat> local_rotations, Span<const glm::vec3> root_translations,
                              Span<float> latents, Span<RootMotion> motion, int batch = 1,
                              Span<RootFrame> frames = {}) {
    UPE_TRY(check(batch, "encode"));
    const std::size_t B = static_cast<std::size_t>(batch);
    if (local_rotations.size() != B * js_ || root_translations.size() != B)
      return Status::error(ErrorCode::size_mismatch,
                           "PresetEncodeContext::encode: %zu rotations, %zu roots for %d x %zu", local_rotations.size(),
                           root_translations.size(), batch, js_);
    const auto t0 = Clock::now();
    FkJob fk{&skel_, batch, local_rotations, root_translations, {}, Span<glm::vec3>(world_.data(), B * js_), {}};
    UPE_TRY(fk.run());
    const double fk_us = timed_ ? std::chrono::duration<double, std::micro>(Clock::now() - t0).count() : 0.0;
    UPE_TRY(encode_positions(Span<const glm::vec3>(world_.data(), B * js_), latents, motion, batch, frames));
    timing_.fk_normalise += fk_us;
    return Status::ok();
  }

  // World joint positions (batch * joints) of the source.
  [[nodiscard]] Status encode_positions(Span<const glm::vec3> world, Span<float> latents, Span<RootMotion> motion,
                                        int batch = 1, Span<RootFrame> frames = {}) {
    UPE_TRY(check(batch, "encode_positions"));
    const std::size_t B = static_cast<std::size_t>(batch), L = static_cast<std::size_t>(core_->latent_size());
    if (world.size() != B * js_ || latents.size() != B * L || motion.size() != B ||
        (!frames.empty() && frames.size() != B))
      return Status::error(ErrorCode::size_mismatch,
                           "PresetEncodeContext: spans do not match %d characters (%zu joints, latent %zu)", batch, js_,
                           L);
    timing_ = RetargetTiming();
    auto t = Clock::now();
    for (std::size_t b = 0; b < B; ++b) {
      const glm::vec3* W = world.data() + b * js_;
      for (std::size_t i = 0; i < n_; ++i) {
        const Fill& r = fill_[i];
        switch (r.kind) {
          case Fill::joint:
            sub_[i] = W[r.a];
            break;
          case Fill::between:
            sub_[i] = W[r.a] + r.u * (W[r.b] - W[r.a]);
            break;
          case Fill::beyond:
            sub_[i] = W[r.b] + r.u * (W[r.b] - W[r.a]);
            break;
        }
      }
      const glm::vec3 l = sub_[static_cast<std::size_t>(il_)], r = sub_[static_cast<std::size_t>(ir_)];
      const glm::vec3 m = 0.5f * (l + r);
      glm::vec3 u = l - r;
      const float ul = glm::length(u);
      u = ul > 1e-9f ? u / ul : glm::vec3(1.0f, 0.0f, 0.0f);
      const float w = glm::length(sub_[static_cast<std::size_t>(ils_)] - sub_[static_cast<std::size_t>(irs_)]);
      sub_[static_cast<std::size_t>(il_)] = m + 0.5f * w * u;
      sub_[static_cast<std::size_t>(ir_)] = m - 0.5f * w * u;
      sub_[static_cast<std::size_t>(ip_)] = m;
      RootFrame fr;
      UPE_TRY(normalise_pose(sub_, ip_, il_, ir_, Span<float>(q_.data() + b * 3 * n_, 3 * n_), fr));
      motion[b] = root_motion(started_[b] ? &prev_[b] : nullptr, fr);
      prev_[b] = fr;
      started_[b] = 1;
      if (!frames.empty()) frames[b] = fr;
    }
    timing_.fk_normalise += since(t);
    t = Clock::now();
    UPE_TRY(preset_->to_anchor().run(mlp_, Span<const float>(q_.data(), B * 3 * n_),
                                     Span<float>(anchor_.data(), B * kAnchorPose), scratch_, batch));
    timing_.f += since(t);
    t = Clock::now();
    UPE_TRY(core_->encoder().run(mlp_, Span<const float>(anchor_.data(), B * kAnchorPose), latents, scratch_, batch));
    timing_.encoder += since(t);
    return Status::ok();
  }

 private:
  using Clock = std::chrono::steady_clock;
  [[nodiscard]] double since(Clock::time_point t) const {
    return timed_ ? std::chrono::duration<double, std::micro>(Clock::now() - t).count() : 0.0;
  }
  [[nodiscard]] Status check(int batch, const char* what) const {
    if (core_ == nullptr)
      return Status::error(ErrorCode::invalid_argument, "PresetEncodeContext::%s: context not created", what);
    if (batch < 1 || batch > max_batch_)
      return Status::error(ErrorCode::size_mismatch, "PresetEncodeContext::%s: batch %d, the context holds 1..%d", what,
                           batch, max_batch_);
    return Status::ok();
  }

  // How each preset joint's position is made from the source's world joints:
  // the mapped joint; a point between two (u in [0,1]); or beyond b on the
  // line a -> b (u = |new| / |a b|).
  struct Fill {
    enum Kind { joint, between, beyond } kind = joint;
    std::size_t a = 0, b = 0;
    float u = 0.0f;
  };
  // Unmapped preset joints (a skeleton without toes, a spine2 or third
  // phalanges): between the nearest mapped anchor ancestor and a mapped anchor
  // descendant by the neutral anchor lengths (spine2); else the only unmapped
  // child of the mapped parent's source joint when there is one (an End Site
  // toe or fingertip); else continued from the mapped parent along its own
  // bone by the neutral length ratio.
  [[nodiscard]] Status plan_fill(const Skeleton& anchor, const Skeleton& s, const JointMap& map) {
    const std::vector<int>& A = preset_->anchor_joints();
    std::vector<int> used(static_cast<std::size_t>(s.joint_count()), 0);
    for (int j : map.joint)
      if (j >= 0) used[static_cast<std::size_t>(j)] = 1;
    auto nlen = [&](int a) { return glm::length(anchor.rest_translations[static_cast<std::size_t>(a)]); };
    auto src = [&](int a) { return static_cast<std::size_t>(map.joint[a]); };
    fill_.assign(A.size(), Fill());
    for (std::size_t i = 0; i < A.size(); ++i) {
      const int a = A[i];
      Fill& f = fill_[i];
      if (map.joint[a] >= 0) {
        f.kind = Fill::joint;
        f.a = src(a);
        continue;
      }
      int up = anchor.parents[static_cast<std::size_t>(a)];
      float d_up = nlen(a);
      while (up >= 0 && map.joint[up] < 0) {
        d_up += nlen(up);
        up = anchor.parents[static_cast<std::size_t>(up)];
      }
      if (up < 0)
        return Status::error(ErrorCode::unknown_joint, "preset: no mapped ancestor for %s", kAnchorJointNames[a]);
      // A mapped descendant (first child chain).
      int down = -1;
      float d_down = 0.0f;
      for (int c = a;;) {
        int next = -1;
        for (int k = 0; k < kAnchorJointCount; ++k)
          if (anchor.parents[static_cast<std::size_t>(k)] == c) {
            next = k;
            break;
          }
        if (next < 0) break;
        d_down += nlen(next);
        if (map.joint[next] >= 0) {
          down = next;
          break;
        }
        c = next;
      }
      if (down >= 0 && d_up + d_down > 0.0f) {
        f.kind = Fill::between;
        f.a = src(up);
        f.b = src(down);
        f.u = d_up / (d_up + d_down);
        continue;
      }
      // The parent's only unused child in the source (an End Site).
      int child = -1, count = 0;
      for (int k = 0; k < s.joint_count(); ++k)
        if (s.parents[static_cast<std::size_t>(k)] == map.joint[up] && !used[static_cast<std::size_t>(k)]) {
          child = k;
          ++count;
        }
      if (count == 1 && up == anchor.parents[static_cast<std::size_t>(a)]) {
        f.kind = Fill::joint;
        f.a = static_cast<std::size_t>(child);
        used[static_cast<std::size_t>(child)] = 1;
        continue;
      }
      const int gp = anchor.parents[static_cast<std::size_t>(up)];
      if (gp < 0 || map.joint[gp] < 0 || !(nlen(up) > 0.0f))
        return Status::error(ErrorCode::unknown_joint, "preset: cannot place the unmapped joint %s",
                             kAnchorJointNames[a]);
      f.kind = Fill::beyond;
      f.a = src(gp);
      f.b = src(up);
      f.u = d_up / nlen(up);
    }
    return Status::ok();
  }

  std::vector<Fill> fill_;
  const CoreModel* core_ = nullptr;
  const PresetModel* preset_ = nullptr;
  Skeleton skel_;
  int max_batch_ = 0;
  bool timed_ = false;
  std::size_t n_ = 0, js_ = 0;
  int ip_ = -1, il_ = -1, ir_ = -1, ils_ = -1, irs_ = -1;
  std::vector<int> src_;
  float root_height_ = 0.0f;
  std::vector<glm::vec3> world_, sub_;
  std::vector<float> q_, anchor_, scratch_;
  std::vector<RootFrame> prev_;
  std::vector<unsigned char> started_;
  RetargetTiming timing_;
  MlpContext mlp_;
};

}  // namespace upe
