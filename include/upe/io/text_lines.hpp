// Small text helpers shared by the motion-file readers (BVH, ASF/AMC): a line
// cursor that counts lines, whitespace tokenising, strict number parsing and
// whole-file reading. Dependency-free (std only), no exceptions, never reads
// past the end of the given text: every function works on std::string_view
// bounds only, so arbitrary (fuzzed) bytes are safe.
#pragma once

#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <system_error>

#include "upe/status.hpp"

namespace upe {
namespace text {

[[nodiscard]] inline bool is_space(char c) {
  // '\r' counts as blank so CRLF files need no special casing; '\0' too, so a
  // stray NUL byte reads as a separator instead of being glued into a token.
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f' || c == '\0';
}

[[nodiscard]] inline char to_lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }

[[nodiscard]] inline bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (to_lower(a[i]) != to_lower(b[i])) return false;
  return true;
}

[[nodiscard]] inline std::string_view trim(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && is_space(s[b])) ++b;
  while (e > b && is_space(s[e - 1])) --e;
  return s.substr(b, e - b);
}

// Blank lines and comment lines ('#' or '//' as the first non-blank
// characters) carry no data in either format.
[[nodiscard]] inline bool is_blank_or_comment(std::string_view line) {
  const std::string_view t = trim(line);
  if (t.empty()) return true;
  if (t[0] == '#') return true;
  return t.size() >= 2 && t[0] == '/' && t[1] == '/';
}

// Iterates over the lines of a text; line numbers are 1-based. Handles "\n",
// "\r\n" and a missing final newline.
class LineCursor {
 public:
  explicit LineCursor(std::string_view text) : text_(text) {}

  // Next raw line (without its terminator). False at the end of the text.
  bool next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const std::size_t nl = text_.find('\n', pos_);
    const std::size_t end = nl == std::string_view::npos ? text_.size() : nl;
    line = text_.substr(pos_, end - pos_);
    pos_ = nl == std::string_view::npos ? text_.size() : nl + 1;
    ++line_number_;
    return true;
  }

  // Next line that is neither blank nor a comment.
  bool next_data(std::string_view& line) {
    while (next(line))
      if (!is_blank_or_comment(line)) return true;
    return false;
  }

  // Number of the line returned last (0 before the first call).
  [[nodiscard]] int line_number() const { return line_number_; }
  [[nodiscard]] bool at_end() const { return pos_ >= text_.size(); }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int line_number_ = 0;
};

// Splits off the next whitespace-separated token of `rest`; false when only
// blanks remain.
inline bool next_token(std::string_view& rest, std::string_view& token) {
  std::size_t b = 0;
  while (b < rest.size() && is_space(rest[b])) ++b;
  if (b == rest.size()) {
    rest = std::string_view();
    return false;
  }
  std::size_t e = b;
  while (e < rest.size() && !is_space(rest[e])) ++e;
  token = rest.substr(b, e - b);
  rest = rest.substr(e);
  return true;
}

[[nodiscard]] inline int count_tokens(std::string_view rest) {
  int n = 0;
  std::string_view tok;
  while (next_token(rest, tok)) ++n;
  return n;
}

// Strict decimal parsing of a whole token: the entire token must be a finite
// number (std::from_chars, so no locale, no exceptions). A leading '+' is
// accepted because some exporters write one; "nan"/"inf" are rejected.
[[nodiscard]] inline bool parse_double(std::string_view token, double& out) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  double v = 0.0;
  const char* first = token.data();
  const char* last = token.data() + token.size();
  const std::from_chars_result r = std::from_chars(first, last, v);
  if (r.ec != std::errc() || r.ptr != last || !std::isfinite(v)) return false;
  out = v;
  return true;
}

// Whole-token integer within [lo, hi].
[[nodiscard]] inline bool parse_int(std::string_view token, long long lo, long long hi, long long& out) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  long long v = 0;
  const char* last = token.data() + token.size();
  const std::from_chars_result r = std::from_chars(token.data(), last, v);
  if (r.ec != std::errc() || r.ptr != last || v < lo || v > hi) return false;
  out = v;
  return true;
}

// A short printable excerpt of a token for error messages (a fuzzed token may
// be long or binary; Status messages are 200 bytes).
class TokenExcerpt {
 public:
  explicit TokenExcerpt(std::string_view token) {
    std::size_t n = 0;
    for (; n < token.size() && n < kMax; ++n) {
      const char c = token[n];
      buf_[n] = (c >= 32 && c < 127) ? c : '?';
    }
    if (token.size() > kMax) {
      buf_[kMax - 3] = buf_[kMax - 2] = buf_[kMax - 1] = '.';
    }
    buf_[n] = '\0';
  }
  [[nodiscard]] const char* c_str() const { return buf_; }

 private:
  static constexpr std::size_t kMax = 40;
  char buf_[kMax + 1] = {};
};

// Reads a whole file into `out`. io_error when it cannot be opened or read.
[[nodiscard]] inline Status read_file(const char* path, std::string& out) {
  out.clear();
  if (path == nullptr) return Status::error(ErrorCode::io_error, "file path is null");
  std::FILE* f = std::fopen(path, "rb");
  if (f == nullptr) return Status::error(ErrorCode::io_error, "cannot open '%.150s'", path);
  char buf[1 << 16];
  bool failed = false;
  for (;;) {
    const std::size_t n = std::fread(buf, 1, sizeof(buf), f);
    out.append(buf, n);
    if (n < sizeof(buf)) {
      failed = std::ferror(f) != 0;
      break;
    }
  }
  std::fclose(f);
  if (failed) return Status::error(ErrorCode::io_error, "read error in '%.150s'", path);
  return Status::ok();
}

}  // namespace text
}  // namespace upe
