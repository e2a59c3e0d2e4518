// CRC-32 with zlib's conventions (reflected polynomial 0xEDB88320, initial value
// and final xor 0xFFFFFFFF), so the training side can use zlib.crc32. Slicing-by-8:
// weights files are verified on every load, and this runs at several GB/s.
#pragma once

#include <cstddef>
#include <cstdint>

#include "upe/span.hpp"

namespace upe {
namespace detail {

struct Crc32Tables {
  uint32_t t[8][256];
};

[[nodiscard]] inline constexpr Crc32Tables make_crc32_tables() {
  Crc32Tables tables{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    tables.t[0][i] = c;
  }
  // t[k][i]: the CRC of byte i followed by k zero bytes, for 8 bytes per step.
  for (int k = 1; k < 8; ++k)
    for (uint32_t i = 0; i < 256; ++i)
      tables.t[k][i] = (tables.t[k - 1][i] >> 8) ^ tables.t[0][tables.t[k - 1][i] & 0xFFu];
  return tables;
}

inline constexpr Crc32Tables kCrc32Tables = make_crc32_tables();

}  // namespace detail

// Continues a CRC like zlib.crc32(data, crc): pass 0 to start, the result of the
// previous call to continue.
[[nodiscard]] inline uint32_t crc32_update(uint32_t crc, const uint8_t* data, std::size_t size) {
  const auto& t = detail::kCrc32Tables.t;
  uint32_t c = ~crc;
  while (size >= 8) {
    const uint32_t lo = c ^ (static_cast<uint32_t>(data[0]) | static_cast<uint32_t>(data[1]) << 8 |
                             static_cast<uint32_t>(data[2]) << 16 | static_cast<uint32_t>(data[3]) << 24);
    c = t[7][lo & 0xFFu] ^ t[6][(lo >> 8) & 0xFFu] ^ t[5][(lo >> 16) & 0xFFu] ^ t[4][lo >> 24] ^ t[3][data[4]] ^
        t[2][data[5]] ^ t[1][data[6]] ^ t[0][data[7]];
    data += 8;
    size -= 8;
  }
  while (size-- > 0) c = t[0][(c ^ *data++) & 0xFFu] ^ (c >> 8);
  return ~c;
}

[[nodiscard]] inline uint32_t crc32(Span<const uint8_t> bytes) { return crc32_update(0, bytes.data(), bytes.size()); }

}  // namespace upe
