// The trained models of training/MODULE_CONTRACT.md, loaded and validated:
// the core (anchor autoencoder) and per-skeleton topology modules (to_anchor = f, from_anchor = g, ik = r).
//
// Loading allocates (packed weights, norm vectors, the skeleton); afterwards a
// model is immutable and may be shared by any number of threads and
// characters. The file bytes are not needed after loading (weights are packed
// into the MLPs, norms copied).
//
// Every network follows the contract's one normalisation rule (section 0.1):
//     y = MLP((x - N.input_mean) / N.input_std) * N.output_std + N.output_mean
// with each vector optional (absent = identity).
// Contract: training/MODULE_CONTRACT.md sections 0.1, 2 and 3
#pragma once

#include <charconv>
#include <cstdint>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "upe/mlp/load_mlp.hpp"
#include "upe/mlp/mlp.hpp"
#include "upe/retarget/anchor.hpp"
#include "upe/rotation.hpp"
#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"
#include "upe/weights/read_file.hpp"
#include "upe/weights/weights_file.hpp"

namespace upe {

inline constexpr int kAnchorPose = kAnchorJointCount * 3;  // 156 floats, joint-major xyz

// An MLP with the contract's optional input/output normalisation.
class NormalisedMlp {
 public:
  [[nodiscard]] static Status load(const WeightsFile& file, std::string_view net, NormalisedMlp& out,
                                   const WeightLoadOptions& options = {}) {
    NormalisedMlp m;
    m.name_ = std::string(net);
    UPE_TRY(load_mlp(file, net, m.mlp_, options));
    UPE_TRY(copy_norm(file, m.name_ + ".input_mean", m.mlp_.input_size(), m.in_mean_));
    UPE_TRY(copy_norm(file, m.name_ + ".input_std", m.mlp_.input_size(), m.in_std_));
    UPE_TRY(copy_norm(file, m.name_ + ".output_mean", m.mlp_.output_size(), m.out_mean_));
    UPE_TRY(copy_norm(file, m.name_ + ".output_std", m.mlp_.output_size(), m.out_std_));
    for (const std::vector<float>* v : {&m.in_std_, &m.out_std_})
      for (float s : *v)
        if (!(s != 0.0f))
          return Status::error(ErrorCode::bad_tensor, "network '%s': a normalisation std is 0", m.name_.c_str());
    out = std::move(m);
    return Status::ok();
  }

  [[nodiscard]] int input_size() const { return mlp_.input_size(); }
  [[nodiscard]] int output_size() const { return mlp_.output_size(); }
  [[nodiscard]] const Mlp& mlp() const { return mlp_; }
  [[nodiscard]] const std::string& name() const { return name_; }
  [[nodiscard]] WeightStorage storage() const { return mlp_.storage(); }

  // in: batch x input_size, out: batch x output_size; scratch: >= batch x
  // input_size floats (holds the normalised input). No allocation.
  [[nodiscard]] Status run(MlpContext& ctx, Span<const float> in, Span<float> out, Span<float> scratch,
                           int batch = 1) const {
    const std::size_t n_in = static_cast<std::size_t>(batch) * static_cast<std::size_t>(input_size());
    Span<const float> x = in;
    if (!in_mean_.empty() || !in_std_.empty()) {
      if (scratch.size() < n_in || in.size() != n_in)
        return Status::error(ErrorCode::size_mismatch, "network '%s': input %zu / scratch %zu floats, need %zu",
                             name_.c_str(), in.size(), scratch.size(), n_in);
      const std::size_t w = static_cast<std::size_t>(input_size());
      for (std::size_t i = 0; i < n_in; ++i) {
        float v = in[i];
        if (!in_mean_.empty()) v -= in_mean_[i % w];
        if (!in_std_.empty()) v /= in_std_[i % w];
        scratch[i] = v;
      }
      x = Span<const float>(scratch.data(), n_in);
    }
    UPE_TRY(mlp_.run(ctx, x, out, batch));
    if (!out_mean_.empty() || !out_std_.empty()) {
      const std::size_t w = static_cast<std::size_t>(output_size());
      for (std::size_t i = 0; i < out.size(); ++i) {
        float v = out[i];
        if (!out_std_.empty()) v *= out_std_[i % w];
        if (!out_mean_.empty()) v += out_mean_[i % w];
        out[i] = v;
      }
    }
    return Status::ok();
  }

 private:
  [[nodiscard]] static Status copy_norm(const WeightsFile& file, const std::string& key, int size,
                                        std::vector<float>& out) {
    const NamedVector* v = file.find_norm(key);
    out.clear();
    if (v == nullptr) return Status::ok();
    if (v->count != static_cast<uint32_t>(size))
      return Status::error(ErrorCode::shape_mismatch, "norm '%s' has %u values, the network's width is %d", key.c_str(),
                           v->count, size);
    out.resize(v->count);
    return v->copy_to(out);
  }

  std::string name_;
  Mlp mlp_;
  std::vector<float> in_mean_, in_std_, out_mean_, out_std_;
};

namespace detail {
[[nodiscard]] inline Status value_int(const WeightsFile& f, std::string_view key, long lo, long hi, int& out) {
  if (!f.has_value(key))
    return Status::error(ErrorCode::missing_tensor, "key/value '%.*s' is missing", static_cast<int>(key.size()),
                         key.data());
  const std::string_view s = f.value(key);
  long v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || v < lo || v > hi)
    return Status::error(ErrorCode::bad_section, "key/value '%.*s' = '%.*s' is not an integer in %ld..%ld",
                         static_cast<int>(key.size()), key.data(), static_cast<int>(s.size()), s.data(), lo, hi);
  out = static_cast<int>(v);
  return Status::ok();
}
[[nodiscard]] inline Status value_float(const WeightsFile& f, std::string_view key, float& out) {
  if (!f.has_value(key))
    return Status::error(ErrorCode::missing_tensor, "key/value '%.*s' is missing", static_cast<int>(key.size()),
                         key.data());
  const std::string_view s = f.value(key);
  float v = 0.0f;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(v))
    return Status::error(ErrorCode::bad_section, "key/value '%.*s' = '%.*s' is not a finite number",
                         static_cast<int>(key.size()), key.data(), static_cast<int>(s.size()), s.data());
  out = v;
  return Status::ok();
}
[[nodiscard]] inline Status expect_kind(const WeightsFile& f, std::string_view kind, const char* what) {
  if (f.module_kind() != kind)
    return Status::error(ErrorCode::incompatible_model, "%s: module kind is '%.*s', expected '%.*s'", what,
                         static_cast<int>(f.module_kind().size()), f.module_kind().data(),
                         static_cast<int>(kind.size()), kind.data());
  return Status::ok();
}
// Reads and validates a weights file, then hands it to `load(file, args...)`.
// The bytes only live for the call: the models copy what they keep (packed weights).
template <class LoadFn>
[[nodiscard]] inline Status load_from_file(const char* path, LoadFn&& load) {
  std::vector<uint8_t> bytes;
  UPE_TRY(read_file_bytes(path, bytes));
  WeightsFile f;
  UPE_TRY(WeightsFile::parse(bytes, f));
  return load(f);
}

// A module file must have been trained against the loaded core (same core_id).
[[nodiscard]] inline Status expect_core(const WeightsFile& f, uint64_t core_id, const char* what) {
  if (f.core_id() != core_id)
    return Status::error(ErrorCode::incompatible_model,
                         "%s '%.*s' was trained against core 0x%016llx, the loaded core is 0x%016llx", what,
                         static_cast<int>(f.skeleton_name().size()), f.skeleton_name().data(),
                         static_cast<unsigned long long>(f.core_id()), static_cast<unsigned long long>(core_id));
  return Status::ok();
}
[[nodiscard]] inline Status expect_shape(const NormalisedMlp& n, int in, int out) {
  if (n.input_size() != in || n.output_size() != out)
    return Status::error(ErrorCode::shape_mismatch, "network '%s' maps %d -> %d, the contract needs %d -> %d",
                         n.name().c_str(), n.input_size(), n.output_size(), in, out);
  return Status::ok();
}
}  // namespace detail

// The anchor autoencoder (MODULE_CONTRACT.md section 2).
class CoreModel {
 public:
  // `options` can re-encode the weights at load (load_mlp.hpp), e.g. run an
  // f32 file with bf16 weights; the core_id stays the file's.
  [[nodiscard]] static Status load(const WeightsFile& f, CoreModel& out, const WeightLoadOptions& options = {}) {
    UPE_TRY(detail::expect_kind(f, "core", "core file"));
    CoreModel c;
    c.core_id_ = f.core_id();
    UPE_TRY(detail::value_int(f, "core.z_dim", 1, 65536, c.z_dim_));
    UPE_TRY(detail::value_int(f, "core.shape_dim", 1, 65536, c.shape_dim_));
    UPE_TRY(NormalisedMlp::load(f, "encoder", c.encoder_, options));
    UPE_TRY(NormalisedMlp::load(f, "offset_decoder", c.offset_decoder_, options));
    UPE_TRY(NormalisedMlp::load(f, "offset_proj", c.offset_proj_, options));
    UPE_TRY(NormalisedMlp::load(f, "pose_decoder", c.pose_decoder_, options));
    c.proj_dim_ = c.offset_proj_.output_size();
    UPE_TRY(detail::expect_shape(c.encoder_, kAnchorPose, c.z_dim_ + c.shape_dim_));
    UPE_TRY(detail::expect_shape(c.offset_decoder_, c.shape_dim_, kAnchorPose));
    UPE_TRY(detail::expect_shape(c.pose_decoder_, c.z_dim_ + c.proj_dim_, kAnchorPose));
    if (c.offset_proj_.input_size() != kAnchorPose)
      return Status::error(ErrorCode::shape_mismatch, "network 'offset_proj' takes %d inputs, the contract needs %d",
                           c.offset_proj_.input_size(), kAnchorPose);
    if (f.has_value("core.proj_dim")) {
      int p = 0;
      UPE_TRY(detail::value_int(f, "core.proj_dim", 1, 65536, p));
      if (p != c.proj_dim_)
        return Status::error(ErrorCode::shape_mismatch, "core.proj_dim is %d but offset_proj gives %d", p, c.proj_dim_);
    }
    if (f.has_skeleton()) {
      UPE_TRY(f.skeleton(c.anchor_));
      if (c.anchor_.joint_count() != kAnchorJointCount)
        return Status::error(ErrorCode::bad_skeleton, "core anchor skeleton has %d joints, expected %d",
                             c.anchor_.joint_count(), kAnchorJointCount);
    }
    out = std::move(c);
    return Status::ok();
  }
  [[nodiscard]] static Status load_file(const char* path, CoreModel& out, const WeightLoadOptions& options = {}) {
    return detail::load_from_file(path, [&](const WeightsFile& f) { return load(f, out, options); });
  }

  [[nodiscard]] uint64_t core_id() const { return core_id_; }
  [[nodiscard]] int z_dim() const { return z_dim_; }
  [[nodiscard]] int shape_dim() const { return shape_dim_; }
  [[nodiscard]] int proj_dim() const { return proj_dim_; }
  // A latent is [z (z_dim) | z_o (shape_dim)], the encoder's output layout.
  [[nodiscard]] int latent_size() const { return z_dim_ + shape_dim_; }
  [[nodiscard]] const Skeleton& anchor_skeleton() const { return anchor_; }
  [[nodiscard]] const NormalisedMlp& encoder() const { return encoder_; }
  [[nodiscard]] const NormalisedMlp& offset_decoder() const { return offset_decoder_; }
  [[nodiscard]] const NormalisedMlp& offset_proj() const { return offset_proj_; }
  [[nodiscard]] const NormalisedMlp& pose_decoder() const { return pose_decoder_; }
  [[nodiscard]] int max_padded_width() const {
    int w = 0;
    for (const NormalisedMlp* n : {&encoder_, &offset_decoder_, &offset_proj_, &pose_decoder_})
      w = n->mlp().max_padded_width() > w ? n->mlp().max_padded_width() : w;
    return w;
  }

 private:
  uint64_t core_id_ = 0;
  int z_dim_ = 0, shape_dim_ = 0, proj_dim_ = 0;
  Skeleton anchor_;
  NormalisedMlp encoder_, offset_decoder_, offset_proj_, pose_decoder_;
};

// One skeleton's module (MODULE_CONTRACT.md section 3).
class TopologyModel {
 public:
  // Validates the pairing with `core` (core_id) as well as the file itself.
  [[nodiscard]] static Status load(const WeightsFile& f, const CoreModel& core, TopologyModel& out,
                                   const WeightLoadOptions& options = {}) {
    UPE_TRY(detail::expect_kind(f, "topology", "topology module"));
    UPE_TRY(detail::expect_core(f, core.core_id(), "module"));
    TopologyModel t;
    t.core_id_ = f.core_id();
    t.name_ = std::string(f.skeleton_name());
    UPE_TRY(f.skeleton(t.skeleton_));
    const int js = t.skeleton_.joint_count();
    int joints = 0;
    UPE_TRY(detail::value_int(f, "topology.joints", 1, Skeleton::kMaxJoints, joints));
    if (joints != js)
      return Status::error(ErrorCode::shape_mismatch, "module '%s': topology.joints = %d but SKEL has %d joints",
                           t.name_.c_str(), joints, js);
    UPE_TRY(detail::value_int(f, "topology.root", 0, js - 1, t.root_));
    UPE_TRY(detail::value_int(f, "topology.left_hip", 0, js - 1, t.left_hip_));
    UPE_TRY(detail::value_int(f, "topology.right_hip", 0, js - 1, t.right_hip_));
    UPE_TRY(detail::value_float(f, "topology.root_height_m", t.root_height_));
    if (!(t.root_height_ > 0.0f))
      return Status::error(ErrorCode::bad_section, "module '%s': topology.root_height_m must be > 0", t.name_.c_str());
    if (f.has_value("topology.convention")) t.convention_ = std::string(f.value("topology.convention"));
    t.gltf_bind_form_ = f.has_value("gltf.rest") && f.value("gltf.rest") == "bind";
    if (f.has_value("ik.frame")) {
      const std::string_view frame = f.value("ik.frame");
      if (frame != "local" && frame != "global")
        return Status::error(ErrorCode::bad_section, "module '%s': ik.frame = '%.*s', expected 'local' or 'global'",
                             t.name_.c_str(), static_cast<int>(frame.size()), frame.data());
      t.ik_global_ = frame == "global";
    }
    UPE_TRY(NormalisedMlp::load(f, "f", t.to_anchor_, options));
    UPE_TRY(NormalisedMlp::load(f, "g", t.from_anchor_, options));
    UPE_TRY(NormalisedMlp::load(f, "ik", t.ik_, options));
    UPE_TRY(detail::expect_shape(t.to_anchor_, js * 3, kAnchorPose));
    UPE_TRY(detail::expect_shape(t.from_anchor_, kAnchorPose, js * 3));
    UPE_TRY(detail::expect_shape(t.ik_, js * 6, js * 6));
    const NamedVector* ao = f.find_norm("anchor_offsets");
    if (ao == nullptr)
      return Status::error(ErrorCode::missing_tensor, "module '%s' has no NORM vector 'anchor_offsets'",
                           t.name_.c_str());
    t.anchor_offsets_.resize(kAnchorPose);
    UPE_TRY(ao->copy_to(t.anchor_offsets_));
    t.end_site_.assign(static_cast<std::size_t>(js), 0);
    std::vector<int> children(static_cast<std::size_t>(js), 0);
    for (int j = 1; j < js; ++j)
      if (t.skeleton_.parents[static_cast<std::size_t>(j)] >= 0)
        ++children[static_cast<std::size_t>(t.skeleton_.parents[static_cast<std::size_t>(j)])];
    for (std::size_t j = 0; j < static_cast<std::size_t>(js); ++j) {
      const std::string& n = t.skeleton_.names[j];
      t.end_site_[j] = children[j] == 0 && n.size() > 4 && n.compare(n.size() - 4, 4, "_end") == 0;
    }
    out = std::move(t);
    return Status::ok();
  }
  [[nodiscard]] static Status load_file(const char* path, const CoreModel& core, TopologyModel& out,
                                        const WeightLoadOptions& options = {}) {
    return detail::load_from_file(path, [&](const WeightsFile& f) { return load(f, core, out, options); });
  }

  [[nodiscard]] const std::string& name() const { return name_; }
  [[nodiscard]] const std::string& convention() const { return convention_; }
  // A glTF character module (MODULE_CONTRACT.md 3.1): its SKEL is the skin's
  // bind pose in identity-rest form, so its rotations are relative to the
  // bind pose and a glTF node needs q = B_parent^T R' B_j (gltf.bind_rotations).
  // The runtime does not convert them yet: decode such a character through
  // MappedTargetContext, or convert the rotations yourself.
  [[nodiscard]] bool gltf_bind_form() const { return gltf_bind_form_; }
  [[nodiscard]] uint64_t core_id() const { return core_id_; }
  [[nodiscard]] const Skeleton& skeleton() const { return skeleton_; }
  [[nodiscard]] int joint_count() const { return skeleton_.joint_count(); }
  [[nodiscard]] int root() const { return root_; }
  [[nodiscard]] int left_hip() const { return left_hip_; }
  [[nodiscard]] int right_hip() const { return right_hip_; }
  [[nodiscard]] float root_height() const { return root_height_; }
  // This skeleton's proportions as anchor offsets (156 floats, metres).
  [[nodiscard]] Span<const float> anchor_offsets() const { return anchor_offsets_; }
  // True for End Site leaves ("<parent>_end"), whose IK output is ignored.
  [[nodiscard]] bool is_end_site(int j) const { return end_site_[static_cast<std::size_t>(j)] != 0; }
  // r's rotations are in the normalised frame (KVAL ik.frame = global) rather than local.
  [[nodiscard]] bool ik_frame_global() const { return ik_global_; }
  // r's output (joint_count() * 6 floats) as local rotations (joint_count() quaternions), End
  // Sites identity. An ik.frame = global module gives each joint's rotation G_j in the normalised
  // frame; the local one is G_parent^-1 G_j, converted in place from the last joint back (parents
  // precede children, so G_parent is still unconverted when its children need it).
  void local_rotations_from_6d(const float* r6, glm::quat* R) const {
    const std::size_t J = end_site_.size();
    for (std::size_t j = 0; j < J; ++j) R[j] = end_site_[j] != 0 ? glm::quat(1, 0, 0, 0) : quat_from_6d(r6 + 6 * j);
    if (!ik_global_) return;
    for (std::size_t j = J; j-- > 1;) {
      const int p = skeleton_.parents[j];
      if (p >= 0 && end_site_[j] == 0) R[j] = glm::normalize(glm::conjugate(R[static_cast<std::size_t>(p)]) * R[j]);
    }
  }
  // The contract's networks (as in training/upe_train/topology.py): f, this
  // skeleton's joints -> the anchor; g, the anchor -> its joints; r, neural IK
  // (joints and offsets -> 6D rotations). The file names them "f", "g", "ik".
  [[nodiscard]] const NormalisedMlp& to_anchor() const { return to_anchor_; }
  [[nodiscard]] const NormalisedMlp& from_anchor() const { return from_anchor_; }
  [[nodiscard]] const NormalisedMlp& ik() const { return ik_; }
  [[nodiscard]] int max_padded_width() const {
    int w = 0;
    for (const NormalisedMlp* n : {&to_anchor_, &from_anchor_, &ik_})
      w = n->mlp().max_padded_width() > w ? n->mlp().max_padded_width() : w;
    return w;
  }

 private:
  std::string name_, convention_;
  bool gltf_bind_form_ = false;
  bool ik_global_ = false;
  uint64_t core_id_ = 0;
  Skeleton skeleton_;
  int root_ = 0, left_hip_ = 0, right_hip_ = 0;
  float root_height_ = 1.0f;
  std::vector<float> anchor_offsets_;
  std::vector<unsigned char> end_site_;
  NormalisedMlp to_anchor_, from_anchor_, ik_;
};

}  // namespace upe
