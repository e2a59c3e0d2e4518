// Whole-file read for loading weights (load time only; allocates).
#pragma once

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

#include "upe/status.hpp"

namespace upe {

// Reads the file at `path` into `out` (replacing its contents). io_error names
// the path and the OS reason. Reads in chunks until EOF rather than trusting a
// size from ftell, so it also works for pipes and files that change size.
[[nodiscard]] inline Status read_file_bytes(const char* path, std::vector<uint8_t>& out) {
  if (path == nullptr) return Status::error(ErrorCode::invalid_argument, "read_file_bytes: path is null");
  std::FILE* f = std::fopen(path, "rb");
  if (f == nullptr) return Status::error(ErrorCode::io_error, "cannot open '%s': %s", path, std::strerror(errno));
  std::vector<uint8_t> bytes;
  constexpr std::size_t kChunk = std::size_t{1} << 20;
  for (;;) {
    const std::size_t used = bytes.size();
    bytes.resize(used + kChunk);
    const std::size_t got = std::fread(bytes.data() + used, 1, kChunk, f);
    bytes.resize(used + got);
    if (got < kChunk) break;
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return Status::error(ErrorCode::io_error, "error while reading '%s'", path);
  out = std::move(bytes);
  return Status::ok();
}

}  // namespace upe
