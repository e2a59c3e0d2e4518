// A small RGB canvas and a dependency-free PNG writer (examples only).
//
// PNG: 8-bit RGB, no interlace; the zlib stream uses stored (uncompressed)
// deflate blocks, so no compressor is needed: zlib header 0x78 0x01, blocks of
// at most 65535 bytes (BFINAL/BTYPE=00, LEN, NLEN), Adler-32 trailer; chunk
// CRCs are CRC-32 (include/upe/weights/crc32.hpp, zlib's polynomial).
// Drawing: thick anti-aliasing-free lines, discs and a 5x7 bitmap font for
// labels (upper-case letters, digits and a few signs).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "upe/status.hpp"
#include "upe/weights/crc32.hpp"

namespace upe_example {

struct Rgb {
  uint8_t r = 0, g = 0, b = 0;
};

class Canvas {
 public:
  Canvas(int w, int h, Rgb bg) : w_(w), h_(h), px_(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) set(x, y, bg);
  }
  [[nodiscard]] int width() const { return w_; }
  [[nodiscard]] int height() const { return h_; }
  [[nodiscard]] const std::vector<uint8_t>& pixels() const { return px_; }

  void set(int x, int y, Rgb c) {
    if (x < 0 || y < 0 || x >= w_ || y >= h_) return;
    uint8_t* p = &px_[(static_cast<std::size_t>(y) * static_cast<std::size_t>(w_) + static_cast<std::size_t>(x)) * 3];
    p[0] = c.r;
    p[1] = c.g;
    p[2] = c.b;
  }
  void disc(float cx, float cy, float radius, Rgb c) {
    const int r = static_cast<int>(std::ceil(radius));
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx)
        if (static_cast<float>(dx * dx + dy * dy) <= radius * radius)
          set(static_cast<int>(std::lround(cx)) + dx, static_cast<int>(std::lround(cy)) + dy, c);
  }
  void line(float x0, float y0, float x1, float y1, float thickness, Rgb c) {
    const float len = std::hypot(x1 - x0, y1 - y0);
    const int steps = static_cast<int>(len * 2.0f) + 1;
    for (int i = 0; i <= steps; ++i) {
      const float u = static_cast<float>(i) / static_cast<float>(steps);
      disc(x0 + (x1 - x0) * u, y0 + (y1 - y0) * u, 0.5f * thickness, c);
    }
  }
  void rect(int x0, int y0, int x1, int y1, Rgb c) {
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) set(x, y, c);
  }
  // Text at (x, y) = top left, `scale` pixels per font pixel.
  void text(int x, int y, const std::string& s, int scale, Rgb c) {
    for (char ch : s) {
      const uint8_t* g = glyph(ch);
      for (int row = 0; row < 7; ++row)
        for (int col = 0; col < 5; ++col)
          if (g[row] & (0x10 >> col))
            rect(x + col * scale, y + row * scale, x + col * scale + scale - 1, y + row * scale + scale - 1, c);
      x += 6 * scale;
    }
  }

 private:
  static const uint8_t* glyph(char ch) {
    // 5x7, one byte per row, bit 4 = leftmost column.
    static const uint8_t kSpace[7] = {0, 0, 0, 0, 0, 0, 0};
    static const uint8_t kDigits[10][7] = {
        {14, 17, 19, 21, 25, 17, 14}, {4, 12, 4, 4, 4, 4, 14},    {14, 17, 1, 2, 4, 8, 31},   {31, 2, 4, 2, 1, 17, 14},
        {2, 6, 10, 18, 31, 2, 2},     {31, 16, 30, 1, 1, 17, 14}, {6, 8, 16, 30, 17, 17, 14}, {31, 1, 2, 4, 8, 8, 8},
        {14, 17, 17, 14, 17, 17, 14}, {14, 17, 17, 15, 1, 2, 12}};
    static const uint8_t kLetters[26][7] = {
        {14, 17, 17, 31, 17, 17, 17}, {30, 17, 17, 30, 17, 17, 30}, {14, 17, 16, 16, 16, 17, 14},
        {28, 18, 17, 17, 17, 18, 28}, {31, 16, 16, 30, 16, 16, 31}, {31, 16, 16, 30, 16, 16, 16},
        {14, 17, 16, 23, 17, 17, 15}, {17, 17, 17, 31, 17, 17, 17}, {14, 4, 4, 4, 4, 4, 14},
        {7, 2, 2, 2, 2, 18, 12},      {17, 18, 20, 24, 20, 18, 17}, {16, 16, 16, 16, 16, 16, 31},
        {17, 27, 21, 21, 17, 17, 17}, {17, 17, 25, 21, 19, 17, 17}, {14, 17, 17, 17, 17, 17, 14},
        {30, 17, 17, 30, 16, 16, 16}, {14, 17, 17, 17, 21, 18, 13}, {30, 17, 17, 30, 20, 18, 17},
        {15, 16, 16, 14, 1, 1, 30},   {31, 4, 4, 4, 4, 4, 4},       {17, 17, 17, 17, 17, 17, 14},
        {17, 17, 17, 17, 17, 10, 4},  {17, 17, 17, 21, 21, 21, 10}, {17, 17, 10, 4, 10, 17, 17},
        {17, 17, 10, 4, 4, 4, 4},     {31, 1, 2, 4, 8, 16, 31}};
    static const uint8_t kDot[7] = {0, 0, 0, 0, 0, 12, 12};
    static const uint8_t kDash[7] = {0, 0, 0, 31, 0, 0, 0};
    static const uint8_t kColon[7] = {0, 12, 12, 0, 12, 12, 0};
    static const uint8_t kSlash[7] = {1, 1, 2, 4, 8, 16, 16};
    static const uint8_t kGt[7] = {8, 4, 2, 1, 2, 4, 8};
    static const uint8_t kUnderscore[7] = {0, 0, 0, 0, 0, 0, 31};
    static const uint8_t kParenL[7] = {2, 4, 8, 8, 8, 4, 2};
    static const uint8_t kParenR[7] = {8, 4, 2, 2, 2, 4, 8};
    if (ch >= '0' && ch <= '9') return kDigits[ch - '0'];
    if (ch >= 'a' && ch <= 'z') ch = static_cast<char>(ch - 'a' + 'A');
    if (ch >= 'A' && ch <= 'Z') return kLetters[ch - 'A'];
    switch (ch) {
      case '.':
        return kDot;
      case '-':
        return kDash;
      case ':':
        return kColon;
      case '/':
        return kSlash;
      case '>':
        return kGt;
      case '_':
        return kUnderscore;
      case '(':
        return kParenL;
      case ')':
        return kParenR;
      default:
        return kSpace;
    }
  }

  int w_, h_;
  std::vector<uint8_t> px_;
};

namespace detail {
inline void put_u32(std::vector<uint8_t>& v, uint32_t x) {
  for (int s = 24; s >= 0; s -= 8) v.push_back(static_cast<uint8_t>(x >> s));
}
inline void chunk(std::vector<uint8_t>& out, const char* type, const std::vector<uint8_t>& data) {
  put_u32(out, static_cast<uint32_t>(data.size()));
  std::vector<uint8_t> td(type, type + 4);
  td.insert(td.end(), data.begin(), data.end());
  out.insert(out.end(), td.begin(), td.end());
  put_u32(out, upe::crc32_update(0, td.data(), td.size()));
}
}  // namespace detail

// The PNG file bytes of a canvas.
[[nodiscard]] inline std::vector<uint8_t> encode_png(const Canvas& c) {
  const std::size_t row = static_cast<std::size_t>(c.width()) * 3;
  std::vector<uint8_t> raw;
  raw.reserve((row + 1) * static_cast<std::size_t>(c.height()));
  for (int y = 0; y < c.height(); ++y) {
    raw.push_back(0);  // filter: none
    const uint8_t* p = c.pixels().data() + static_cast<std::size_t>(y) * row;
    raw.insert(raw.end(), p, p + row);
  }
  std::vector<uint8_t> z = {0x78, 0x01};
  std::size_t pos = 0;
  do {
    const std::size_t n = raw.size() - pos < 65535 ? raw.size() - pos : 65535;
    z.push_back(pos + n == raw.size() ? 1 : 0);
    z.push_back(static_cast<uint8_t>(n & 0xFF));
    z.push_back(static_cast<uint8_t>(n >> 8));
    z.push_back(static_cast<uint8_t>(~n & 0xFF));
    z.push_back(static_cast<uint8_t>((~n >> 8) & 0xFF));
    z.insert(z.end(), raw.begin() + static_cast<std::ptrdiff_t>(pos),
             raw.begin() + static_cast<std::ptrdiff_t>(pos + n));
    pos += n;
  } while (pos < raw.size());
  uint32_t a = 1, b = 0;  // Adler-32
  for (uint8_t v : raw) {
    a = (a + v) % 65521u;
    b = (b + a) % 65521u;
  }
  detail::put_u32(z, (b << 16) | a);
  std::vector<uint8_t> out = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  std::vector<uint8_t> ihdr;
  detail::put_u32(ihdr, static_cast<uint32_t>(c.width()));
  detail::put_u32(ihdr, static_cast<uint32_t>(c.height()));
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});  // 8-bit, RGB, deflate, no filter method, no interlace
  detail::chunk(out, "IHDR", ihdr);
  detail::chunk(out, "IDAT", z);
  detail::chunk(out, "IEND", {});
  return out;
}

[[nodiscard]] inline upe::Status write_png(const std::string& path, const Canvas& c) {
  const std::vector<uint8_t> bytes = encode_png(c);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return upe::Status::error(upe::ErrorCode::io_error, "cannot open %s for writing", path.c_str());
  const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  if (std::fclose(f) != 0 || !ok) return upe::Status::error(upe::ErrorCode::io_error, "cannot write %s", path.c_str());
  return upe::Status::ok();
}

}  // namespace upe_example
