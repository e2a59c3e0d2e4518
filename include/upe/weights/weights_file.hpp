// A validated, zero-copy view over a upe weights file (weights_format/SPEC.md).
//
// WeightsFile::parse checks everything up front — header, checksum, section
// table, every tensor entry and payload, every string — so that afterwards
// nothing read through the view can be out of bounds, misaligned relative to
// the file, or non-finite. The view points into caller-owned bytes (a
// std::vector from read_file_bytes, or a memory-mapped file), which must outlive
// it. Parsing allocates small index vectors (it runs at load time); lookups
// and reads do not.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "upe/skeleton.hpp"
#include "upe/span.hpp"
#include "upe/status.hpp"
#include "upe/weights/crc32.hpp"
#include "upe/weights/format.hpp"
#include "upe/weights/half.hpp"

namespace upe {

struct TensorView {
  std::string_view name;
  DType dtype = DType::f32;
  uint32_t rank = 0;
  uint32_t shape[4] = {0, 0, 0, 0};  // row-major, last dimension fastest; unused dims are 0
  const uint8_t* data = nullptr;     // little-endian elements; aligned as (buffer + 64*k)
  uint64_t byte_size = 0;

  [[nodiscard]] uint64_t element_count() const {
    uint64_t n = 1;
    for (uint32_t i = 0; i < rank; ++i) n *= shape[i];  // cannot overflow: parse checked byte_size
    return n;
  }
};

// Element i of a tensor as float (f16/bf16 widened exactly). i < element_count().
[[nodiscard]] inline float tensor_element(const TensorView& t, uint64_t i) {
  switch (t.dtype) {
    case DType::f32:
      return bits_to_float(weights_format::load_u32(t.data + 4 * i));
    case DType::f16:
      return f16_to_f32(weights_format::load_u16(t.data + 2 * i));
    case DType::bf16:
      return bf16_to_f32(weights_format::load_u16(t.data + 2 * i));
  }
  return 0.0f;
}

// Copies a whole tensor out as float32; out.size() must equal element_count().
[[nodiscard]] inline Status tensor_to_f32(const TensorView& t, Span<float> out) {
  const uint64_t n = t.element_count();
  if (out.size() != n)
    return Status::error(ErrorCode::size_mismatch, "tensor '%.*s' has %llu elements, the output holds %zu",
                         static_cast<int>(t.name.size()), t.name.data(), static_cast<unsigned long long>(n),
                         out.size());
  for (uint64_t i = 0; i < n; ++i) out[i] = tensor_element(t, i);
  return Status::ok();
}

// A named float32 vector from the NORM section. Values are not aligned in the
// file, so they are only accessed through memcpy.
struct NamedVector {
  std::string_view name;
  const uint8_t* data = nullptr;
  uint32_t count = 0;

  [[nodiscard]] float operator[](uint32_t i) const { return bits_to_float(weights_format::load_u32(data + 4u * i)); }

  [[nodiscard]] Status copy_to(Span<float> out) const {
    if (out.size() != count)
      return Status::error(ErrorCode::size_mismatch, "norm '%.*s' has %u values, the output holds %zu",
                           static_cast<int>(name.size()), name.data(), count, out.size());
    for (uint32_t i = 0; i < count; ++i) out[i] = (*this)[i];
    return Status::ok();
  }
};

struct KeyValue {
  std::string_view key;
  std::string_view value;
};

namespace detail {

using weights_format::load_u16;
using weights_format::load_u32;
using weights_format::load_u64;

// printf arguments for a string_view.
#define UPE_SV(sv) static_cast<int>((sv).size()), (sv).data()

[[nodiscard]] inline bool range_in(uint64_t offset, uint64_t size, uint64_t total) {
  return offset <= total && size <= total - offset;  // no overflow, unlike offset + size <= total
}

// A fourcc for messages; bytes that are not printable ASCII show as '?'.
struct TagText {
  char s[5];
  explicit TagText(uint32_t tag) {
    for (int i = 0; i < 4; ++i) {
      const auto c = static_cast<char>((tag >> (8 * i)) & 0xFFu);
      s[i] = (c >= 0x20 && c < 0x7F) ? c : '?';
    }
    s[4] = '\0';
  }
};

// Strict UTF-8 (no overlong forms, surrogates or code points above U+10FFFF)
// and no NUL byte, which would truncate the string for C APIs.
[[nodiscard]] inline bool valid_utf8_text(const uint8_t* p, uint64_t n) {
  uint64_t i = 0;
  while (i < n) {
    const uint8_t c = p[i];
    if (c == 0) return false;
    if (c < 0x80) {
      ++i;
      continue;
    }
    uint64_t len;
    uint32_t cp;
    uint32_t min;
    if ((c & 0xE0u) == 0xC0u) {
      len = 2, cp = c & 0x1Fu, min = 0x80;
    } else if ((c & 0xF0u) == 0xE0u) {
      len = 3, cp = c & 0x0Fu, min = 0x800;
    } else if ((c & 0xF8u) == 0xF0u) {
      len = 4, cp = c & 0x07u, min = 0x10000;
    } else {
      return false;
    }
    if (len > n - i) return false;
    for (uint64_t k = 1; k < len; ++k) {
      if ((p[i + k] & 0xC0u) != 0x80u) return false;
      cp = (cp << 6) | (p[i + k] & 0x3Fu);
    }
    if (cp < min || cp > 0x10FFFFu || (cp >= 0xD800u && cp <= 0xDFFFu)) return false;
    i += len;
  }
  return true;
}

// Bounds-checked sequential reads inside one section. Every read either
// succeeds entirely inside the section or fails without moving.
class SectionReader {
 public:
  SectionReader(const uint8_t* file, uint64_t offset, uint64_t size, uint32_t tag)
      : file_(file), end_(offset + size), pos_(offset), tag_(tag) {}

  [[nodiscard]] uint64_t remaining() const { return end_ - pos_; }
  [[nodiscard]] uint64_t position() const { return pos_; }

  [[nodiscard]] bool bytes(uint64_t n, const uint8_t*& out) {
    if (n > remaining()) return false;
    out = file_ + pos_;
    pos_ += n;
    return true;
  }
  [[nodiscard]] bool u32(uint32_t& v) {
    const uint8_t* p;
    if (!bytes(4, p)) return false;
    v = load_u32(p);
    return true;
  }
  [[nodiscard]] bool u64(uint64_t& v) {
    const uint8_t* p;
    if (!bytes(8, p)) return false;
    v = load_u64(p);
    return true;
  }

  [[nodiscard]] Status overrun(const char* what) const {
    return Status::error(ErrorCode::bad_section, "section '%s': %s at offset %llu runs past the section end",
                         TagText(tag_).s, what, static_cast<unsigned long long>(pos_));
  }

  // u32 length + UTF-8 bytes.
  [[nodiscard]] Status str(const char* what, std::string_view& out) {
    const uint64_t at = pos_;
    uint32_t len;
    const uint8_t* p;
    if (!u32(len)) return overrun(what);
    if (!bytes(len, p)) {
      pos_ = at;
      return overrun(what);
    }
    if (!valid_utf8_text(p, len))
      return Status::error(ErrorCode::bad_section, "section '%s': %s at offset %llu is not valid UTF-8 text",
                           TagText(tag_).s, what, static_cast<unsigned long long>(at));
    out = std::string_view(reinterpret_cast<const char*>(p), len);
    return Status::ok();
  }

 private:
  const uint8_t* file_;
  uint64_t end_, pos_;  // absolute; the section range was bounds-checked
  uint32_t tag_;
};

struct Header {
  uint16_t major = 0, minor = 0;
  uint32_t checksum = 0, section_count = 0;
  uint64_t file_size = 0, table_offset = 0;
};

struct SectionRef {
  uint32_t tag = 0, flags = 0;
  uint64_t offset = 0, size = 0;
  bool present = false;
};

// The v1 sections, by index.
enum KnownSection : int { kModule, kTensors, kData, kSkeleton, kNorms, kValues, kKnownCount };

[[nodiscard]] inline int known_section_index(uint32_t tag) {
  using namespace weights_format;
  const uint32_t tags[kKnownCount] = {kTagModule, kTagTensors, kTagData, kTagSkeleton, kTagNorms, kTagValues};
  for (int i = 0; i < kKnownCount; ++i)
    if (tags[i] == tag) return i;
  return -1;
}

// Identification, version and size: everything that must hold before the
// checksum is even meaningful.
[[nodiscard]] inline Status check_header(Span<const uint8_t> bytes, Header& h) {
  using namespace weights_format;
  const uint8_t* b = bytes.data();
  if (bytes.size() < kHeaderSize)
    return Status::error(ErrorCode::truncated, "file is %zu bytes, shorter than the %zu-byte header", bytes.size(),
                         kHeaderSize);
  if (std::memcmp(b + kOffMagic, kMagic, sizeof kMagic) != 0)
    return Status::error(ErrorCode::bad_magic, "file does not start with the upe weights magic 'UPEWGHTS'");
  const uint32_t tag = load_u32(b + kOffEndianTag);
  if (tag == kEndianTagSwapped)
    return Status::error(ErrorCode::wrong_endianness, "file was written big-endian; upe weights are little-endian");
  if (tag != kEndianTag)
    return Status::error(ErrorCode::bad_magic, "endianness tag 0x%08x is neither little- nor big-endian", tag);
  h.major = load_u16(b + kOffVersionMajor);
  h.minor = load_u16(b + kOffVersionMinor);
  if (h.major != kVersionMajor)
    return Status::error(ErrorCode::unsupported_version, "format version %u.%u, this reader supports %u.x", h.major,
                         h.minor, kVersionMajor);
  h.checksum = load_u32(b + kOffChecksum);
  h.section_count = load_u32(b + kOffSectionCount);
  h.file_size = load_u64(b + kOffFileSize);
  h.table_offset = load_u64(b + kOffSectionTable);
  if (h.file_size > bytes.size())
    return Status::error(ErrorCode::truncated, "header says %llu bytes, the data has %zu",
                         static_cast<unsigned long long>(h.file_size), bytes.size());
  if (h.file_size < bytes.size())
    return Status::error(ErrorCode::bad_section, "data has %llu trailing bytes after the declared file size %llu",
                         static_cast<unsigned long long>(bytes.size() - h.file_size),
                         static_cast<unsigned long long>(h.file_size));
  return Status::ok();
}

// CRC-32 of the file with the checksum field taken as zero.
[[nodiscard]] inline uint32_t weights_checksum(Span<const uint8_t> bytes) {
  using weights_format::kOffChecksum;
  const uint8_t zeros[4] = {0, 0, 0, 0};
  uint32_t c = crc32_update(0, bytes.data(), kOffChecksum);
  c = crc32_update(c, zeros, 4);
  return crc32_update(c, bytes.data() + kOffChecksum + 4, bytes.size() - kOffChecksum - 4);
}

struct ByteRange {
  uint64_t begin, end;
  uint32_t tag;  // 0 for the header and the section table
};

// Sections, the header and the table must not share bytes: an overlap would
// let one section's contents be reinterpreted as another's.
[[nodiscard]] inline Status check_disjoint(std::vector<ByteRange> ranges) {
  std::sort(ranges.begin(), ranges.end(), [](const ByteRange& a, const ByteRange& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  for (std::size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i - 1].end > ranges[i].begin)
      return Status::error(
          ErrorCode::bad_section, "section '%s' [%llu, %llu) overlaps '%s' at %llu",
          ranges[i - 1].tag ? TagText(ranges[i - 1].tag).s : "header/table",
          static_cast<unsigned long long>(ranges[i - 1].begin), static_cast<unsigned long long>(ranges[i - 1].end),
          ranges[i].tag ? TagText(ranges[i].tag).s : "header/table", static_cast<unsigned long long>(ranges[i].begin));
  return Status::ok();
}

[[nodiscard]] inline Status check_section_entry(const SectionRef& s, uint64_t file_size) {
  using namespace weights_format;
  const uint64_t align = s.tag == kTagData ? kPayloadAlign : kSectionAlign;
  if (s.offset % align != 0)
    return Status::error(ErrorCode::misaligned, "section '%s' offset %llu is not a multiple of %llu", TagText(s.tag).s,
                         static_cast<unsigned long long>(s.offset), static_cast<unsigned long long>(align));
  if (!range_in(s.offset, s.size, file_size))
    return Status::error(ErrorCode::truncated, "section '%s' [%llu, +%llu) runs past the end of the file (%llu bytes)",
                         TagText(s.tag).s, static_cast<unsigned long long>(s.offset),
                         static_cast<unsigned long long>(s.size), static_cast<unsigned long long>(file_size));
  return Status::ok();
}

// Validates the section table; fills known[] with the v1 sections found.
[[nodiscard]] inline Status read_section_table(Span<const uint8_t> bytes, const Header& h,
                                               SectionRef (&known)[kKnownCount]) {
  using namespace weights_format;
  if (h.section_count == 0 || h.section_count > kMaxSections)
    return Status::error(ErrorCode::bad_section, "section count %u is not in 1..%u", h.section_count, kMaxSections);
  if (h.table_offset % kSectionAlign != 0)
    return Status::error(ErrorCode::misaligned, "section table offset %llu is not a multiple of 8",
                         static_cast<unsigned long long>(h.table_offset));
  const uint64_t table_size = uint64_t{h.section_count} * kSectionEntrySize;
  if (!range_in(h.table_offset, table_size, h.file_size))
    return Status::error(ErrorCode::truncated, "section table [%llu, +%llu) runs past the end of the file",
                         static_cast<unsigned long long>(h.table_offset), static_cast<unsigned long long>(table_size));
  std::vector<ByteRange> ranges = {{0, kHeaderSize, 0}, {h.table_offset, h.table_offset + table_size, 0}};
  for (uint32_t i = 0; i < h.section_count; ++i) {
    const uint8_t* e = bytes.data() + h.table_offset + uint64_t{i} * kSectionEntrySize;
    SectionRef s{load_u32(e), load_u32(e + 4), load_u64(e + 8), load_u64(e + 16), true};
    UPE_TRY(check_section_entry(s, h.file_size));
    ranges.push_back({s.offset, s.offset + s.size, s.tag});
    const int k = known_section_index(s.tag);
    if (k < 0) {
      if (s.flags & kFlagRequired)
        return Status::error(ErrorCode::unknown_required_section,
                             "section '%s' is marked required but this reader does not know it", TagText(s.tag).s);
      continue;  // unknown optional section: skipped by design
    }
    if (known[k].present) return Status::error(ErrorCode::bad_section, "section '%s' appears twice", TagText(s.tag).s);
    known[k] = s;
  }
  UPE_TRY(check_disjoint(std::move(ranges)));
  for (int k : {kModule, kTensors, kData})
    if (!known[k].present)
      return Status::error(ErrorCode::bad_section, "mandatory section '%s' is missing",
                           TagText(k == kModule    ? kTagModule
                                   : k == kTensors ? kTagTensors
                                                   : kTagData)
                               .s);
  return Status::ok();
}

// Checks every element's stored bits, so NaN/Inf never reach a network.
[[nodiscard]] inline Status check_tensor_finite(const TensorView& t) {
  const uint64_t n = t.element_count();
  for (uint64_t i = 0; i < n; ++i) {
    bool finite = false;
    switch (t.dtype) {
      case DType::f32:
        finite = f32_bits_finite(load_u32(t.data + 4 * i));
        break;
      case DType::f16:
        finite = f16_bits_finite(load_u16(t.data + 2 * i));
        break;
      case DType::bf16:
        finite = bf16_bits_finite(load_u16(t.data + 2 * i));
        break;
    }
    if (!finite)
      return Status::error(ErrorCode::non_finite, "tensor '%.*s' element %llu is NaN or Inf", UPE_SV(t.name),
                           static_cast<unsigned long long>(i));
  }
  return Status::ok();
}

// Name field: 1..63 bytes of UTF-8, then zeros to the end of the 64 bytes.
[[nodiscard]] inline Status parse_tensor_name(const uint8_t* e, uint32_t index, std::string_view& name) {
  using weights_format::kTensorNameCapacity;
  std::size_t len = 0;
  while (len < kTensorNameCapacity && e[len] != 0) ++len;
  bool padded = len > 0 && len < kTensorNameCapacity;
  for (std::size_t i = len; padded && i < kTensorNameCapacity; ++i) padded = e[i] == 0;
  if (!padded)
    return Status::error(ErrorCode::bad_tensor,
                         "tensor entry %u: name is empty, longer than 63 bytes or not zero-padded", index);
  if (!valid_utf8_text(e, len))
    return Status::error(ErrorCode::bad_tensor, "tensor entry %u: name is not valid UTF-8", index);
  name = std::string_view(reinterpret_cast<const char*>(e), len);
  return Status::ok();
}

// dtype, rank, shape and byte size; the element count is computed overflow-safely.
[[nodiscard]] inline Status parse_tensor_shape(const uint8_t* e, TensorView& t) {
  using namespace weights_format;
  const uint32_t code = load_u32(e + kOffTensorDType);
  const uint32_t esize = dtype_size(code);
  if (esize == 0) return Status::error(ErrorCode::bad_tensor, "tensor '%.*s': unknown dtype %u", UPE_SV(t.name), code);
  t.dtype = static_cast<DType>(code);
  t.rank = load_u32(e + kOffTensorRank);
  if (t.rank < 1 || t.rank > kMaxRank)
    return Status::error(ErrorCode::bad_tensor, "tensor '%.*s': rank %u is not in 1..4", UPE_SV(t.name), t.rank);
  uint64_t count = 1;
  for (uint32_t i = 0; i < kMaxRank; ++i) {
    t.shape[i] = load_u32(e + kOffTensorShape + 4 * i);
    const bool used = i < t.rank;
    if (used ? t.shape[i] == 0 : t.shape[i] != 0)
      return Status::error(ErrorCode::bad_tensor, "tensor '%.*s': dimension %u is %u (rank %u)", UPE_SV(t.name), i,
                           t.shape[i], t.rank);
    // Each dim < 2^32 and at most 4 of them: stop as soon as the product could overflow.
    if (used && count > UINT64_MAX / esize / t.shape[i])
      return Status::error(ErrorCode::bad_tensor, "tensor '%.*s': shape is too large", UPE_SV(t.name));
    if (used) count *= t.shape[i];
  }
  t.byte_size = load_u64(e + kOffTensorByteSize);
  if (t.byte_size != count * esize)
    return Status::error(ErrorCode::bad_tensor, "tensor '%.*s': byte size %llu != %llu elements x %u bytes",
                         UPE_SV(t.name), static_cast<unsigned long long>(t.byte_size),
                         static_cast<unsigned long long>(count), esize);
  return Status::ok();
}

// Payload placement: 64-aligned, in the file, inside DATA.
[[nodiscard]] inline Status place_tensor(Span<const uint8_t> bytes, const SectionRef& data, uint64_t offset,
                                         TensorView& t) {
  using weights_format::kPayloadAlign;
  if (offset % kPayloadAlign != 0)
    return Status::error(ErrorCode::misaligned, "tensor '%.*s': payload offset %llu is not a multiple of 64",
                         UPE_SV(t.name), static_cast<unsigned long long>(offset));
  if (!range_in(offset, t.byte_size, bytes.size()))
    return Status::error(ErrorCode::truncated, "tensor '%.*s': payload [%llu, +%llu) runs past the end of the file",
                         UPE_SV(t.name), static_cast<unsigned long long>(offset),
                         static_cast<unsigned long long>(t.byte_size));
  if (offset < data.offset || !range_in(offset - data.offset, t.byte_size, data.size))
    return Status::error(ErrorCode::bad_tensor, "tensor '%.*s': payload [%llu, +%llu) is outside section 'DATA'",
                         UPE_SV(t.name), static_cast<unsigned long long>(offset),
                         static_cast<unsigned long long>(t.byte_size));
  t.data = bytes.data() + offset;
  return Status::ok();
}

[[nodiscard]] inline Status check_payloads_disjoint(const std::vector<TensorView>& tensors) {
  std::vector<const TensorView*> by_offset;
  by_offset.reserve(tensors.size());
  for (const TensorView& t : tensors) by_offset.push_back(&t);
  std::sort(by_offset.begin(), by_offset.end(),
            [](const TensorView* a, const TensorView* b) { return a->data < b->data; });
  for (std::size_t i = 1; i < by_offset.size(); ++i)
    if (by_offset[i - 1]->data + by_offset[i - 1]->byte_size > by_offset[i]->data)
      return Status::error(ErrorCode::bad_tensor, "payloads of tensors '%.*s' and '%.*s' overlap",
                           UPE_SV(by_offset[i - 1]->name), UPE_SV(by_offset[i]->name));
  return Status::ok();
}

// Indices of `tensors` sorted by name; a duplicate name is an error.
[[nodiscard]] inline Status index_tensor_names(const std::vector<TensorView>& tensors, std::vector<uint32_t>& sorted) {
  sorted.resize(tensors.size());
  for (std::size_t i = 0; i < sorted.size(); ++i) sorted[i] = static_cast<uint32_t>(i);
  std::sort(sorted.begin(), sorted.end(), [&](uint32_t a, uint32_t b) { return tensors[a].name < tensors[b].name; });
  for (std::size_t i = 1; i < sorted.size(); ++i)
    if (tensors[sorted[i - 1]].name == tensors[sorted[i]].name)
      return Status::error(ErrorCode::bad_tensor, "tensor name '%.*s' appears twice", UPE_SV(tensors[sorted[i]].name));
  return Status::ok();
}

[[nodiscard]] inline Status parse_tensor_table(Span<const uint8_t> bytes, const SectionRef& tens,
                                               const SectionRef& data, std::vector<TensorView>& out) {
  using namespace weights_format;
  SectionReader r(bytes.data(), tens.offset, tens.size, tens.tag);
  uint32_t count, entry_size;
  uint64_t reserved;
  if (!r.u32(count) || !r.u32(entry_size) || !r.u64(reserved)) return r.overrun("tensor table header");
  if (entry_size < kTensorEntrySize || entry_size % 8 != 0)
    return Status::error(ErrorCode::bad_section, "tensor entry size %u is not a multiple of 8 >= %zu", entry_size,
                         kTensorEntrySize);
  if (uint64_t{count} * entry_size > r.remaining()) return r.overrun("tensor table");  // before reserving
  out.clear();
  out.reserve(count);
  for (uint32_t i = 0; i < count; ++i) {
    const uint8_t* e = nullptr;
    if (!r.bytes(entry_size, e)) return r.overrun("tensor entry");
    TensorView t;
    UPE_TRY(parse_tensor_name(e, i, t.name));
    UPE_TRY(parse_tensor_shape(e, t));
    UPE_TRY(place_tensor(bytes, data, load_u64(e + kOffTensorOffset), t));
    UPE_TRY(check_tensor_finite(t));
    out.push_back(t);
  }
  return check_payloads_disjoint(out);
}

[[nodiscard]] inline Status parse_module(Span<const uint8_t> bytes, const SectionRef& s, uint64_t& core_id,
                                         std::string_view& kind, std::string_view& skeleton_name) {
  SectionReader r(bytes.data(), s.offset, s.size, s.tag);
  if (!r.u64(core_id)) return r.overrun("core id");
  UPE_TRY(r.str("module kind", kind));
  UPE_TRY(r.str("skeleton name", skeleton_name));
  if (kind.empty()) return Status::error(ErrorCode::bad_section, "section 'MODL': module kind is empty");
  return Status::ok();
}

[[nodiscard]] inline float load_f32(const uint8_t* p) { return bits_to_float(load_u32(p)); }

// SKEL into an upe::Skeleton, then the same validation FK relies on.
[[nodiscard]] inline Status parse_skeleton(Span<const uint8_t> bytes, const SectionRef& s, Skeleton& out) {
  SectionReader r(bytes.data(), s.offset, s.size, s.tag);
  uint32_t n;
  if (!r.u32(n)) return r.overrun("joint count");
  if (n == 0) return Status::error(ErrorCode::bad_skeleton, "skeleton section has 0 joints");
  if (n > weights_format::kMaxJoints)
    return Status::error(ErrorCode::too_many_joints, "skeleton has %u joints, the maximum is %u", n,
                         weights_format::kMaxJoints);
  const uint8_t *parents, *offsets, *rotations;
  if (!r.bytes(4ull * n, parents) || !r.bytes(12ull * n, offsets) || !r.bytes(16ull * n, rotations))
    return r.overrun("joint arrays");
  out = Skeleton();
  for (uint32_t j = 0; j < n; ++j) {
    std::string_view name;
    UPE_TRY(r.str("joint name", name));
    const uint8_t* o = offsets + 12ull * j;
    const uint8_t* q = rotations + 16ull * j;
    out.add_joint(std::string(name), static_cast<int>(static_cast<int32_t>(load_u32(parents + 4ull * j))),
                  glm::vec3(load_f32(o), load_f32(o + 4), load_f32(o + 8)),
                  glm::quat(load_f32(q), load_f32(q + 4), load_f32(q + 8), load_f32(q + 12)));
  }
  return validate_skeleton(out);
}

// Sorting, not pairwise comparison: a crafted section can hold ~100k entries per MiB.
[[nodiscard]] inline Status check_unique(std::vector<std::string_view> names, const char* what) {
  std::sort(names.begin(), names.end());
  const auto dup = std::adjacent_find(names.begin(), names.end());
  if (dup != names.end()) return Status::error(ErrorCode::bad_section, "%s '%.*s' appears twice", what, UPE_SV(*dup));
  return Status::ok();
}

[[nodiscard]] inline Status parse_norms(Span<const uint8_t> bytes, const SectionRef& s, std::vector<NamedVector>& out) {
  SectionReader r(bytes.data(), s.offset, s.size, s.tag);
  uint32_t count;
  if (!r.u32(count)) return r.overrun("norm count");
  // No reserve(count): each entry needs >= 9 bytes, so a bogus count fails at the section end.
  for (uint32_t i = 0; i < count; ++i) {
    NamedVector v;
    UPE_TRY(r.str("norm name", v.name));
    if (!r.u32(v.count)) return r.overrun("norm length");
    if (!r.bytes(4ull * v.count, v.data)) return r.overrun("norm values");
    if (v.name.empty() || v.count == 0)
      return Status::error(ErrorCode::bad_section, "section 'NORM': entry %u has an empty name or no values", i);
    for (uint32_t k = 0; k < v.count; ++k)
      if (!f32_bits_finite(load_u32(v.data + 4ull * k)))
        return Status::error(ErrorCode::non_finite, "norm '%.*s' value %u is NaN or Inf", UPE_SV(v.name), k);
    out.push_back(v);
  }
  std::vector<std::string_view> names;
  for (const NamedVector& v : out) names.push_back(v.name);
  return check_unique(std::move(names), "norm");
}

[[nodiscard]] inline Status parse_values(Span<const uint8_t> bytes, const SectionRef& s, std::vector<KeyValue>& out) {
  SectionReader r(bytes.data(), s.offset, s.size, s.tag);
  uint32_t count;
  if (!r.u32(count)) return r.overrun("key/value count");
  for (uint32_t i = 0; i < count; ++i) {
    KeyValue kv;
    UPE_TRY(r.str("key", kv.key));
    UPE_TRY(r.str("value", kv.value));
    if (kv.key.empty()) return Status::error(ErrorCode::bad_section, "section 'KVAL': entry %u has an empty key", i);
    out.push_back(kv);
  }
  std::vector<std::string_view> keys;
  for (const KeyValue& kv : out) keys.push_back(kv.key);
  return check_unique(std::move(keys), "key");
}

#undef UPE_SV

}  // namespace detail

class WeightsFile {
 public:
  // Validates `bytes` completely and, on success, makes `out` a view of it.
  // On failure `out` is left unchanged.
  [[nodiscard]] static Status parse(Span<const uint8_t> bytes, WeightsFile& out) {
    WeightsFile f;
    detail::Header h;
    UPE_TRY(detail::check_header(bytes, h));
    const uint32_t actual = detail::weights_checksum(bytes);
    if (actual != h.checksum)
      return Status::error(ErrorCode::bad_checksum, "checksum 0x%08x does not match the contents (0x%08x)", h.checksum,
                           actual);
    detail::SectionRef known[detail::kKnownCount];
    UPE_TRY(detail::read_section_table(bytes, h, known));
    UPE_TRY(detail::parse_module(bytes, known[detail::kModule], f.core_id_, f.module_kind_, f.skeleton_name_));
    UPE_TRY(detail::parse_tensor_table(bytes, known[detail::kTensors], known[detail::kData], f.tensors_));
    UPE_TRY(detail::index_tensor_names(f.tensors_, f.sorted_));
    if (known[detail::kSkeleton].present) {
      UPE_TRY(detail::parse_skeleton(bytes, known[detail::kSkeleton], f.skeleton_));
      f.has_skeleton_ = true;
    }
    if (known[detail::kNorms].present) UPE_TRY(detail::parse_norms(bytes, known[detail::kNorms], f.norms_));
    if (known[detail::kValues].present) UPE_TRY(detail::parse_values(bytes, known[detail::kValues], f.values_));
    f.version_major_ = h.major;
    f.version_minor_ = h.minor;
    out = std::move(f);
    return Status::ok();
  }

  // Tensor lookup by exact name (binary search); nullptr if absent.
  [[nodiscard]] const TensorView* find_tensor(std::string_view name) const {
    const auto it = std::lower_bound(sorted_.begin(), sorted_.end(), name,
                                     [&](uint32_t i, std::string_view n) { return tensors_[i].name < n; });
    return it != sorted_.end() && tensors_[*it].name == name ? &tensors_[*it] : nullptr;
  }
  // In file order (writers sort by name).
  [[nodiscard]] Span<const TensorView> tensors() const { return {tensors_.data(), tensors_.size()}; }

  [[nodiscard]] std::string_view value(std::string_view key) const {
    const KeyValue* kv = find_value(key);
    return kv ? kv->value : std::string_view();
  }
  [[nodiscard]] bool has_value(std::string_view key) const { return find_value(key) != nullptr; }
  [[nodiscard]] Span<const KeyValue> values() const { return {values_.data(), values_.size()}; }

  [[nodiscard]] std::string_view module_kind() const { return module_kind_; }
  [[nodiscard]] std::string_view skeleton_name() const { return skeleton_name_; }
  [[nodiscard]] uint64_t core_id() const { return core_id_; }
  [[nodiscard]] uint16_t version_major() const { return version_major_; }
  [[nodiscard]] uint16_t version_minor() const { return version_minor_; }

  [[nodiscard]] const NamedVector* find_norm(std::string_view name) const {
    for (const NamedVector& v : norms_)
      if (v.name == name) return &v;
    return nullptr;
  }
  [[nodiscard]] Span<const NamedVector> norms() const { return {norms_.data(), norms_.size()}; }

  [[nodiscard]] bool has_skeleton() const { return has_skeleton_; }
  // Copies the (already validated) skeleton; bad_skeleton if the file has none.
  [[nodiscard]] Status skeleton(Skeleton& out) const {
    if (!has_skeleton_) return Status::error(ErrorCode::bad_skeleton, "weights file has no skeleton section");
    out = skeleton_;
    return Status::ok();
  }

 private:
  [[nodiscard]] const KeyValue* find_value(std::string_view key) const {
    for (const KeyValue& kv : values_)
      if (kv.key == key) return &kv;
    return nullptr;
  }

  std::vector<TensorView> tensors_;
  std::vector<uint32_t> sorted_;  // tensors_ indices ordered by name
  std::vector<NamedVector> norms_;
  std::vector<KeyValue> values_;
  std::string_view module_kind_, skeleton_name_;
  uint64_t core_id_ = 0;
  uint16_t version_major_ = 0, version_minor_ = 0;
  bool has_skeleton_ = false;
  Skeleton skeleton_;
};

}  // namespace upe
