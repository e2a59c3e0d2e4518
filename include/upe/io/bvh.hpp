// BVH (Biovision hierarchy) reader: text -> upe::Skeleton + upe::Motion in
// the upe convention (metres, Y up, facing +Z, +X = character's left).
// Dependency-free: std, glm and upe headers only. No exceptions, no recursion
// (nesting depth cannot overflow the stack), bounds-checked everywhere, so any
// byte string is a valid input: bad files give ErrorCode::parse_error with the
// line number in the message.
//
// What is accepted:
//  * HIERARCHY / ROOT / JOINT / End Site / OFFSET / CHANNELS / MOTION /
//    "Frames:" / "Frame Time:", keywords in any case; CRLF or LF; blank lines
//    and comment lines ('#' or '//' first) anywhere. One ROOT per file.
//  * Any subset and order of the six channels per joint (0..6 channels, no
//    duplicates), on any joint, End Sites excepted.
//  * Each frame is one line with exactly the total channel count of numbers.
//
// Channel semantics:
//  * Rotation channels are degrees. "Zrotation Xrotation Yrotation" means
//    R = Rz * Rx * Ry (intrinsic rotations applied in the listed order, column
//    vectors), whatever the order and wherever position channels sit between.
//    Missing rotation axes are zero.
//  * Position channels give the joint's local translation; each listed
//    component replaces that component of the OFFSET (unlisted ones keep the
//    OFFSET value). Joint 0's result goes to Motion::root_translations (every
//    frame; the OFFSET when the root has no position channels). When a
//    non-root joint has position channels, Motion::local_translations holds
//    all joints' local translations for every frame.
//  * Rest rotations are identity (BVH rest frames are aligned with the file's
//    axes); the per-frame rotations are full local rotations, as FkJob wants.
//  * End Sites become joints named "<parent name>_end" with an identity
//    rotation (kept by default: IK needs end effectors), or are dropped with
//    BvhOptions::keep_end_sites = false.
//
// Units and up axis are inferred from the animation (docs/CONVENTIONS.md)
// unless BvhOptions gives them; BvhInfo and convention::Resolved report what
// was used. End Sites count towards Skeleton::kMaxJoints while inferring.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/io/text_lines.hpp"
#include "upe/motion.hpp"
#include "upe/skeleton.hpp"
#include "upe/status.hpp"

namespace upe {

struct BvhOptions {
  float scale = 0.0f;          // metres per file unit; 0 = infer from the skeleton's height
  Axis up = Axis::infer;       // the file's up axis
  Axis forward = Axis::infer;  // the direction the character faces in the file
  bool keep_end_sites = true;  // End Sites as "<parent>_end" joints
};

struct BvhInfo {
  float scale_applied = 0.0f;           // metres per file unit
  const char* unit_name = "";           // "metres", "centimetres", "cmu_units", "normalised", "explicit", ...
  Axis source_up = Axis::infer;         // the file's up axis that became +Y
  Axis source_forward = Axis::infer;    // the file's forward axis that became +Z
  float source_height = 0.0f;           // standing height along up, file units
  int channel_count = 0;                // numbers per frame line
  int line_count = 0;                   // lines in the text
  bool has_local_translations = false;  // a non-root joint has position channels
};

namespace bvh_detail {

enum class Channel : std::uint8_t { x_pos, y_pos, z_pos, x_rot, y_rot, z_rot };

[[nodiscard]] inline bool channel_from_name(std::string_view s, Channel& out) {
  static constexpr struct {
    const char* name;
    Channel channel;
  } kNames[] = {{"Xposition", Channel::x_pos}, {"Yposition", Channel::y_pos}, {"Zposition", Channel::z_pos},
                {"Xrotation", Channel::x_rot}, {"Yrotation", Channel::y_rot}, {"Zrotation", Channel::z_rot}};
  for (const auto& n : kNames)
    if (text::iequals(s, n.name)) {
      out = n.channel;
      return true;
    }
  return false;
}

struct JointInfo {
  int line = 0;  // line of its ROOT / JOINT / End keyword
  bool has_offset = false;
  int channel_count = 0;
  Channel channels[6] = {};
  int first_value = 0;  // index of its first number on a frame line
};

// Whitespace tokens with the line each came from; blank and comment lines skipped.
class TokenReader {
 public:
  explicit TokenReader(std::string_view t) : lines_(t) {}

  bool next(std::string_view& token) {
    for (;;) {
      if (text::next_token(rest_, token)) {
        line_ = lines_.line_number();
        return true;
      }
      std::string_view l;
      if (!lines_.next_data(l)) {
        line_ = lines_.line_number();
        return false;
      }
      rest_ = l;
    }
  }
  // The unread part of the current line (consumed).
  std::string_view take_rest_of_line() {
    const std::string_view r = rest_;
    rest_ = std::string_view();
    return text::trim(r);
  }
  [[nodiscard]] int line() const { return line_; }
  text::LineCursor& lines() { return lines_; }

 private:
  text::LineCursor lines_;
  std::string_view rest_;
  int line_ = 0;
};

[[nodiscard]] inline Status error_at(int line, const char* what) {
  return Status::error(ErrorCode::parse_error, "BVH line %d: %s", line, what);
}

// The hierarchy in file units, plus what the frame lines need.
struct Hierarchy {
  convention::RawSkeleton raw;
  std::vector<JointInfo> joints;
  int total_channels = 0;
  bool non_root_positions = false;
};

class HierarchyParser {
 public:
  HierarchyParser(TokenReader& r, Hierarchy& h) : r_(r), h_(h) {}

  // Reads from HIERARCHY up to and including the MOTION line.
  [[nodiscard]] Status parse() {
    std::string_view tok;
    if (!r_.next(tok) || !text::iequals(tok, "HIERARCHY"))
      return error_at(r_.line(), "expected 'HIERARCHY' at the start of the file");
    if (!r_.next(tok) || !text::iequals(tok, "ROOT")) return error_at(r_.line(), "expected 'ROOT' after HIERARCHY");
    UPE_TRY(open_joint(false));
    while (!stack_.empty()) UPE_TRY(block_item());
    if (!r_.next(tok)) return error_at(r_.line(), "missing 'MOTION' after the hierarchy");
    if (text::iequals(tok, "ROOT"))
      return error_at(r_.line(), "a second ROOT is not supported (one skeleton per file)");
    if (!text::iequals(tok, "MOTION")) return unexpected(tok, "expected 'MOTION' after the hierarchy");
    if (!r_.take_rest_of_line().empty()) return error_at(r_.line(), "unexpected text after 'MOTION'");
    return Status::ok();
  }

 private:
  [[nodiscard]] Status unexpected(std::string_view tok, const char* expected) {
    const text::TokenExcerpt t(tok);
    return Status::error(ErrorCode::parse_error, "BVH line %d: %s, found '%s'", r_.line(), expected, t.c_str());
  }

  // After ROOT / JOINT / End: the name (the rest of the line), then '{'.
  [[nodiscard]] Status open_joint(bool end_site) {
    const int line = r_.line();
    std::string_view name = r_.take_rest_of_line();
    bool brace_on_line = false;
    if (!name.empty() && name.back() == '{') {  // "JOINT Hips {"
      brace_on_line = true;
      name = text::trim(name.substr(0, name.size() - 1));
    }
    const int parent = stack_.empty() ? -1 : stack_.back();
    std::string full;
    if (end_site) {
      if (!text::iequals(name, "Site")) return error_at(line, "expected 'End Site'");
      full = h_.raw.names[static_cast<std::size_t>(parent)] + "_end";
    } else {
      if (name.empty()) return error_at(line, "joint without a name");
      full = std::string(name);
    }
    if (h_.raw.names.size() >= 2 * static_cast<std::size_t>(Skeleton::kMaxJoints))
      return Status::error(ErrorCode::too_many_joints, "BVH line %d: more than %d joints", line,
                           2 * Skeleton::kMaxJoints);
    for (const std::string& n : h_.raw.names)
      if (n == full) {
        const text::TokenExcerpt t(full);
        return Status::error(ErrorCode::parse_error, "BVH line %d: joint name '%s' is used twice", line, t.c_str());
      }
    h_.raw.names.push_back(std::move(full));
    h_.raw.parents.push_back(parent);
    h_.raw.offsets.emplace_back(0.0);
    h_.raw.is_end_site.push_back(end_site ? 1 : 0);
    JointInfo info;
    info.line = line;
    info.first_value = h_.total_channels;
    h_.joints.push_back(info);
    if (!brace_on_line) {
      std::string_view tok;
      if (!r_.next(tok)) return error_at(r_.line(), "missing '{' at the end of the file");
      if (tok != "{") return unexpected(tok, "expected '{'");
    }
    stack_.push_back(static_cast<int>(h_.raw.names.size()) - 1);
    return Status::ok();
  }

  // One item inside the innermost open block.
  [[nodiscard]] Status block_item() {
    const int j = stack_.back();
    JointInfo& info = h_.joints[static_cast<std::size_t>(j)];
    const bool is_end = h_.raw.is_end_site[static_cast<std::size_t>(j)] != 0;
    std::string_view tok;
    if (!r_.next(tok)) {
      const text::TokenExcerpt t(h_.raw.names[static_cast<std::size_t>(j)]);
      return Status::error(ErrorCode::parse_error, "BVH line %d: end of file, missing '}' for '%s' opened at line %d",
                           r_.line(), t.c_str(), info.line);
    }
    if (tok == "}") {
      if (!info.has_offset) return error_at(r_.line(), "block closed without an OFFSET");
      stack_.pop_back();
      return Status::ok();
    }
    if (text::iequals(tok, "OFFSET")) return offset(j);
    if (text::iequals(tok, "CHANNELS")) {
      if (is_end) return error_at(r_.line(), "an End Site cannot have CHANNELS");
      return channels(j);
    }
    if (text::iequals(tok, "JOINT") || text::iequals(tok, "End")) {
      if (is_end) return error_at(r_.line(), "an End Site cannot have children");
      return open_joint(text::iequals(tok, "End"));
    }
    if (text::iequals(tok, "MOTION"))
      return error_at(r_.line(), "'MOTION' before the hierarchy is closed (missing '}')");
    return unexpected(tok, "expected OFFSET, CHANNELS, JOINT, End Site or '}'");
  }

  [[nodiscard]] Status offset(int j) {
    JointInfo& info = h_.joints[static_cast<std::size_t>(j)];
    if (info.has_offset) return error_at(r_.line(), "a second OFFSET in one block");
    glm::dvec3 v(0.0);
    for (int k = 0; k < 3; ++k) {
      std::string_view tok;
      if (!r_.next(tok)) return error_at(r_.line(), "end of file inside OFFSET");
      if (!text::parse_double(tok, v[k])) return unexpected(tok, "OFFSET needs 3 numbers");
    }
    h_.raw.offsets[static_cast<std::size_t>(j)] = v;
    info.has_offset = true;
    return Status::ok();
  }

  [[nodiscard]] Status channels(int j) {
    JointInfo& info = h_.joints[static_cast<std::size_t>(j)];
    if (info.channel_count != 0) return error_at(r_.line(), "a second CHANNELS in one block");
    std::string_view tok;
    long long count = 0;
    if (!r_.next(tok)) return error_at(r_.line(), "end of file inside CHANNELS");
    if (!text::parse_int(tok, 0, 6, count)) return unexpected(tok, "CHANNELS needs a count 0..6");
    bool seen[6] = {};
    for (long long k = 0; k < count; ++k) {
      if (!r_.next(tok)) return error_at(r_.line(), "end of file inside CHANNELS");
      Channel c;
      if (!channel_from_name(tok, c)) {
        const text::TokenExcerpt t(tok);
        return Status::error(ErrorCode::parse_error, "BVH line %d: unknown channel '%s'", r_.line(), t.c_str());
      }
      const int ci = static_cast<int>(c);
      if (seen[ci]) return error_at(r_.line(), "a channel is listed twice");
      seen[ci] = true;
      info.channels[k] = c;
      if (j != 0 && ci <= static_cast<int>(Channel::z_pos)) h_.non_root_positions = true;
    }
    info.channel_count = static_cast<int>(count);
    info.first_value = h_.total_channels;
    h_.total_channels += info.channel_count;
    return Status::ok();
  }

  TokenReader& r_;
  Hierarchy& h_;
  std::vector<int> stack_;  // open blocks, innermost last
};

// One joint's rotation and translation from its numbers on a frame line.
inline void joint_pose(const JointInfo& info, const glm::dvec3& offset, const double* values, glm::dquat& q,
                       glm::dvec3& t) {
  static constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
  q = glm::dquat(1, 0, 0, 0);
  t = offset;
  for (int k = 0; k < info.channel_count; ++k) {
    const double v = values[info.first_value + k];
    switch (info.channels[k]) {
      case Channel::x_pos:
        t.x = v;
        break;
      case Channel::y_pos:
        t.y = v;
        break;
      case Channel::z_pos:
        t.z = v;
        break;
      case Channel::x_rot:
        q = q * glm::angleAxis(v * kDegToRad, glm::dvec3(1, 0, 0));
        break;
      case Channel::y_rot:
        q = q * glm::angleAxis(v * kDegToRad, glm::dvec3(0, 1, 0));
        break;
      case Channel::z_rot:
        q = q * glm::angleAxis(v * kDegToRad, glm::dvec3(0, 0, 1));
        break;
    }
  }
}

// "Frames: N" and "Frame Time: t".
[[nodiscard]] inline Status motion_header(text::LineCursor& lines, int& frames, double& frame_time) {
  std::string_view line;
  if (!lines.next_data(line)) return error_at(lines.line_number(), "missing 'Frames:' after MOTION");
  std::string_view rest = line, tok;
  (void)text::next_token(rest, tok);
  std::string_view value = text::trim(rest);
  if (text::iequals(tok, "Frames") && !value.empty() && value[0] == ':')
    value = text::trim(value.substr(1));
  else if (!text::iequals(tok, "Frames:"))
    return error_at(lines.line_number(), "expected 'Frames:'");
  long long n = 0;
  if (!text::parse_int(value, 0, 100000000, n)) return error_at(lines.line_number(), "bad frame count");
  frames = static_cast<int>(n);

  if (!lines.next_data(line)) return error_at(lines.line_number(), "missing 'Frame Time:'");
  rest = line;
  std::string_view t1, t2;
  (void)text::next_token(rest, t1);
  (void)text::next_token(rest, t2);
  value = text::trim(rest);
  if (text::iequals(t2, "Time") && !value.empty() && value[0] == ':')
    value = text::trim(value.substr(1));
  else if (!text::iequals(t1, "Frame") || !text::iequals(t2, "Time:"))
    return error_at(lines.line_number(), "expected 'Frame Time:'");
  double ft = 0.0;
  if (!text::parse_double(value, ft) || !(ft > 0.0)) return error_at(lines.line_number(), "bad frame time");
  frame_time = ft;
  return Status::ok();
}

[[nodiscard]] inline Status parse_frame_line(std::string_view line, int line_no, int frame, int expected,
                                             std::vector<double>& values) {
  values.clear();
  std::string_view rest = line, tok;
  while (text::next_token(rest, tok)) {
    double v = 0.0;
    if (!text::parse_double(tok, v)) {
      const text::TokenExcerpt t(tok);
      return Status::error(ErrorCode::parse_error, "BVH line %d: bad number '%s' in frame %d", line_no, t.c_str(),
                           frame);
    }
    values.push_back(v);
    if (static_cast<int>(values.size()) > expected) break;
  }
  if (static_cast<int>(values.size()) != expected) {
    const int got = static_cast<int>(values.size()) > expected ? text::count_tokens(line) : int(values.size());
    return Status::error(ErrorCode::parse_error, "BVH line %d: frame %d has %d values, expected %d", line_no, frame,
                         got, expected);
  }
  return Status::ok();
}

// Parses the text and converts it with `conv` (the default Resolved: the
// file's own units and axes).
[[nodiscard]] inline Status convert(std::string_view text, const convention::Resolved& conv, bool keep_end_sites,
                                    Skeleton& out_skeleton, Motion& out_motion, BvhInfo* info) {
  out_skeleton = Skeleton{};
  out_motion = Motion{};
  Hierarchy h;
  TokenReader reader(text);
  UPE_TRY(HierarchyParser(reader, h).parse());

  // Output joints: raw joints minus dropped End Sites (leaves, so the
  // depth-first order and parent indices stay valid).
  const std::size_t raw_n = h.raw.names.size();
  std::vector<int> out_index(raw_n, -1);
  Skeleton skel;
  for (std::size_t j = 0; j < raw_n; ++j) {
    if (h.raw.is_end_site[j] != 0 && !keep_end_sites) continue;
    const int p = h.raw.parents[j];
    out_index[j] = skel.add_joint(h.raw.names[j], p < 0 ? -1 : out_index[static_cast<std::size_t>(p)],
                                  convention::convert_vector(conv, h.raw.offsets[j]));
  }
  if (skel.joint_count() > Skeleton::kMaxJoints)
    return Status::error(ErrorCode::too_many_joints, "BVH: %d joints, the maximum is %d", skel.joint_count(),
                         Skeleton::kMaxJoints);
  UPE_TRY(validate_skeleton(skel));

  text::LineCursor& lines = reader.lines();
  int frames = 0;
  double frame_time = 0.0;
  UPE_TRY(motion_header(lines, frames, frame_time));
  if (frames > 0 && h.total_channels == 0)
    return error_at(lines.line_number(), "frames given but the hierarchy has no channels");

  Motion m;
  m.frame_count = 0;
  m.joint_count = skel.joint_count();
  m.frame_time = frame_time;
  std::vector<double> values;
  values.reserve(static_cast<std::size_t>(h.total_channels) + 1);
  std::string_view line;
  for (int f = 0; f < frames; ++f) {
    if (!lines.next_data(line))
      return Status::error(ErrorCode::parse_error, "BVH line %d: the file ends after %d frames, but 'Frames:' says %d",
                           lines.line_number(), f, frames);
    UPE_TRY(parse_frame_line(line, lines.line_number(), f, h.total_channels, values));
    for (std::size_t j = 0; j < raw_n; ++j) {
      if (out_index[j] < 0) continue;
      glm::dquat q;
      glm::dvec3 t;
      joint_pose(h.joints[j], h.raw.offsets[j], values.data(), q, t);
      m.local_rotations.push_back(convention::convert_rotation(conv, q));
      if (j == 0) m.root_translations.push_back(convention::convert_vector(conv, t));
      if (h.non_root_positions) m.local_translations.push_back(convention::convert_vector(conv, t));
    }
    m.frame_count = f + 1;
  }
  if (lines.next_data(line))
    return Status::error(ErrorCode::parse_error, "BVH line %d: more frame lines than 'Frames: %d'", lines.line_number(),
                         frames);
  if (info != nullptr) {
    info->scale_applied = static_cast<float>(conv.scale);
    info->unit_name = conv.unit_name;
    info->source_up = conv.source_up;
    info->source_forward = conv.source_forward;
    info->source_height = static_cast<float>(conv.source_height);
    info->channel_count = h.total_channels;
    info->line_count = lines.line_number();
    info->has_local_translations = h.non_root_positions;
  }
  out_skeleton = std::move(skel);
  out_motion = std::move(m);
  return Status::ok();
}

}  // namespace bvh_detail

// Parses BVH text: once in the file's own units and axes (End Sites kept) to
// infer the conventions from the animation (docs/CONVENTIONS.md), then again
// converted. `conventions`, when given, receives what was inferred.
[[nodiscard]] inline Status parse_bvh(std::string_view text, const BvhOptions& options, Skeleton& out_skeleton,
                                      Motion& out_motion, BvhInfo* info = nullptr,
                                      convention::Resolved* conventions = nullptr) {
  out_skeleton = Skeleton{};
  out_motion = Motion{};
  Skeleton file_skeleton;
  Motion file_motion;
  UPE_TRY(bvh_detail::convert(text, convention::Resolved{}, true, file_skeleton, file_motion, nullptr));
  convention::Samples samples;
  UPE_TRY(convention::sample_clip(file_skeleton, file_motion, samples));
  convention::Resolved conv;
  UPE_TRY(convention::resolve(file_skeleton.names, file_skeleton.parents, samples, static_cast<double>(options.scale),
                              0.0, "", options.up, options.forward, conv));
  file_skeleton = Skeleton{};
  file_motion = Motion{};
  UPE_TRY(bvh_detail::convert(text, conv, options.keep_end_sites, out_skeleton, out_motion, info));
  if (conventions != nullptr) *conventions = conv;
  return Status::ok();
}

// Reads and parses a BVH file; io_error when it cannot be read.
[[nodiscard]] inline Status read_bvh_file(const std::string& path, const BvhOptions& options, Skeleton& out_skeleton,
                                          Motion& out_motion, BvhInfo* info = nullptr,
                                          convention::Resolved* conventions = nullptr) {
  out_skeleton = Skeleton{};
  out_motion = Motion{};
  std::string text;
  UPE_TRY(text::read_file(path.c_str(), text));
  return parse_bvh(text, options, out_skeleton, out_motion, info, conventions);
}

}  // namespace upe
