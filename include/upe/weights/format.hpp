// Constants of the upe weights file format v1 (weights_format/SPEC.md is the
// normative description) and endian-independent little-endian loads.
#pragma once

#include <cstddef>
#include <cstdint>

namespace upe {

// Element type of a tensor payload. Values are the on-disk codes.
enum class DType : uint32_t { f32 = 1, f16 = 2, bf16 = 3 };

// Bytes per element, or 0 for a code that is not a DType.
[[nodiscard]] inline constexpr uint32_t dtype_size(uint32_t code) {
  return code == 1 ? 4u : (code == 2 || code == 3) ? 2u : 0u;
}

[[nodiscard]] inline constexpr const char* dtype_name(DType d) {
  return d == DType::f32 ? "f32" : d == DType::f16 ? "f16" : d == DType::bf16 ? "bf16" : "unknown";
}

namespace weights_format {

inline constexpr uint8_t kMagic[8] = {'U', 'P', 'E', 'W', 'G', 'H', 'T', 'S'};
// Stored little-endian as 4D 3C 2B 1A; a big-endian writer would store 1A 2B 3C 4D.
inline constexpr uint32_t kEndianTag = 0x1A2B3C4Du;
inline constexpr uint32_t kEndianTagSwapped = 0x4D3C2B1Au;
inline constexpr uint16_t kVersionMajor = 1;
inline constexpr uint16_t kVersionMinor = 0;

// Header field offsets (the header is 64 bytes).
inline constexpr std::size_t kHeaderSize = 64;
inline constexpr std::size_t kOffMagic = 0;
inline constexpr std::size_t kOffEndianTag = 8;
inline constexpr std::size_t kOffVersionMajor = 12;
inline constexpr std::size_t kOffVersionMinor = 14;
inline constexpr std::size_t kOffChecksum = 16;
inline constexpr std::size_t kOffSectionCount = 20;
inline constexpr std::size_t kOffFileSize = 24;
inline constexpr std::size_t kOffSectionTable = 32;

// Section table entry: tag[4], flags u32, offset u64, size u64, reserved u64.
inline constexpr std::size_t kSectionEntrySize = 32;
inline constexpr uint32_t kMaxSections = 64;
inline constexpr uint32_t kFlagRequired = 1u;
inline constexpr uint64_t kSectionAlign = 8;
inline constexpr uint64_t kPayloadAlign = 64;

// Tensor table: count u32, entry_size u32, reserved u64, then entries.
inline constexpr std::size_t kTensorTableHeaderSize = 16;
inline constexpr std::size_t kTensorEntrySize = 104;    // v1.0; later minors may use more
inline constexpr std::size_t kTensorNameCapacity = 64;  // 63 bytes + at least one NUL
inline constexpr std::size_t kOffTensorDType = 64;
inline constexpr std::size_t kOffTensorRank = 68;
inline constexpr std::size_t kOffTensorShape = 72;
inline constexpr std::size_t kOffTensorOffset = 88;
inline constexpr std::size_t kOffTensorByteSize = 96;
inline constexpr uint32_t kMaxRank = 4;

inline constexpr uint32_t kMaxJoints = 1024;

// A fourcc as the u32 read little-endian from its four bytes.
[[nodiscard]] inline constexpr uint32_t fourcc(const char (&s)[5]) {
  return static_cast<uint32_t>(static_cast<uint8_t>(s[0])) | static_cast<uint32_t>(static_cast<uint8_t>(s[1])) << 8 |
         static_cast<uint32_t>(static_cast<uint8_t>(s[2])) << 16 |
         static_cast<uint32_t>(static_cast<uint8_t>(s[3])) << 24;
}
inline constexpr uint32_t kTagModule = fourcc("MODL");
inline constexpr uint32_t kTagTensors = fourcc("TENS");
inline constexpr uint32_t kTagData = fourcc("DATA");
inline constexpr uint32_t kTagSkeleton = fourcc("SKEL");
inline constexpr uint32_t kTagNorms = fourcc("NORM");
inline constexpr uint32_t kTagValues = fourcc("KVAL");

// Loads assemble bytes explicitly: correct on any host, no alignment needed,
// and compilers turn them into a single load on little-endian machines.
[[nodiscard]] inline uint16_t load_u16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | p[1] << 8); }
[[nodiscard]] inline uint32_t load_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 | static_cast<uint32_t>(p[2]) << 16 |
         static_cast<uint32_t>(p[3]) << 24;
}
[[nodiscard]] inline uint64_t load_u64(const uint8_t* p) {
  return static_cast<uint64_t>(load_u32(p)) | static_cast<uint64_t>(load_u32(p + 4)) << 32;
}
inline void store_u32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
inline void store_u64(uint8_t* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}

}  // namespace weights_format
}  // namespace upe
