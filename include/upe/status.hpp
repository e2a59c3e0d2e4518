// Errors as values: every fallible upe call returns a Status. No exceptions, no heap.
#pragma once

#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <new>
#include <stdexcept>

#if defined(__GNUC__) || defined(__clang__)
#define UPE_PRINTF_FORMAT(fmt_index, args_index) __attribute__((format(printf, fmt_index, args_index)))
#else
#define UPE_PRINTF_FORMAT(fmt_index, args_index)
#endif

namespace upe {

enum class ErrorCode : int {
  ok = 0,
  invalid_argument,  // a caller-supplied value is out of range or non-finite
  size_mismatch,     // a span or joint count does not match what the model expects
  io_error,          // a file could not be opened or read
  parse_error,       // a text format (BVH, ASF/AMC) is malformed
  bad_magic,         // weights file does not start with the upe magic
  unsupported_version,
  wrong_endianness,
  truncated,   // a size or offset points beyond the end of the data
  misaligned,  // a payload offset breaks the format's alignment rule
  bad_checksum,
  bad_section,  // a section's own layout is inconsistent
  unknown_required_section,
  bad_tensor,  // tensor table entry inconsistent (dtype, rank, size)
  missing_tensor,
  shape_mismatch,  // tensors do not chain into a valid network
  non_finite,      // NaN or Inf where only finite values are allowed
  bad_skeleton,    // parent order, cycle, names, rest values
  too_many_joints,
  unknown_joint,
  incompatible_model,  // a module trained against another core, wrong module kind
  out_of_memory,       // an allocation at load / creation time failed (or its size overflowed)
};

[[nodiscard]] inline const char* error_code_name(ErrorCode c) {
  switch (c) {
    case ErrorCode::ok:
      return "ok";
    case ErrorCode::invalid_argument:
      return "invalid_argument";
    case ErrorCode::size_mismatch:
      return "size_mismatch";
    case ErrorCode::io_error:
      return "io_error";
    case ErrorCode::parse_error:
      return "parse_error";
    case ErrorCode::bad_magic:
      return "bad_magic";
    case ErrorCode::unsupported_version:
      return "unsupported_version";
    case ErrorCode::wrong_endianness:
      return "wrong_endianness";
    case ErrorCode::truncated:
      return "truncated";
    case ErrorCode::misaligned:
      return "misaligned";
    case ErrorCode::bad_checksum:
      return "bad_checksum";
    case ErrorCode::bad_section:
      return "bad_section";
    case ErrorCode::unknown_required_section:
      return "unknown_required_section";
    case ErrorCode::bad_tensor:
      return "bad_tensor";
    case ErrorCode::missing_tensor:
      return "missing_tensor";
    case ErrorCode::shape_mismatch:
      return "shape_mismatch";
    case ErrorCode::non_finite:
      return "non_finite";
    case ErrorCode::bad_skeleton:
      return "bad_skeleton";
    case ErrorCode::too_many_joints:
      return "too_many_joints";
    case ErrorCode::unknown_joint:
      return "unknown_joint";
    case ErrorCode::incompatible_model:
      return "incompatible_model";
    case ErrorCode::out_of_memory:
      return "out_of_memory";
  }
  return "unknown_error";
}

// A result code plus a human-readable message in a fixed buffer, so that
// building an error never allocates (it may be produced on the per-frame path).
// Success is cheap: ok() sets only the code; the message buffer is written only
// by error() and read only when the code is not ok.
class [[nodiscard]] Status {
 public:
  // Room for the longest message upe builds (the joint-map error naming all 15
  // required anchor joints, ~225 characters); longer ones are cut, never overflow.
  static constexpr int kMessageCapacity = 256;

  // The message buffer is deliberately left uninitialised (see above).
  Status() noexcept {}  // NOLINT(cppcoreguidelines-pro-type-member-init)

  [[nodiscard]] static Status ok() noexcept { return Status(); }

  // printf-style message; the format attribute lets the compiler check arguments.
  [[nodiscard]] static Status error(ErrorCode code, const char* fmt, ...) UPE_PRINTF_FORMAT(2, 3) {
    Status s;
    s.code_ = code;
    s.message_[0] = '\0';  // in case vsnprintf fails
    va_list args;
    va_start(args, fmt);
    std::vsnprintf(s.message_, sizeof(s.message_), fmt, args);
    va_end(args);
    return s;
  }

  [[nodiscard]] bool is_ok() const { return code_ == ErrorCode::ok; }
  explicit operator bool() const { return is_ok(); }
  [[nodiscard]] ErrorCode code() const { return code_; }
  // "ok" for success, else the error's message.
  [[nodiscard]] const char* message() const { return code_ == ErrorCode::ok ? "ok" : message_; }

 private:
  ErrorCode code_ = ErrorCode::ok;
  char message_[kMessageCapacity];  // valid only when code_ != ok
};

namespace detail {
// Load-time API boundary: runs `body` (which may grow std::vectors or strings)
// and turns an allocation failure into ErrorCode::out_of_memory instead of an
// exception. Without exceptions (-fno-exceptions) it just runs `body`.
template <class F>
[[nodiscard]] inline Status catch_allocation_failure(const char* where, F&& body) {
#if defined(__cpp_exceptions) || defined(__EXCEPTIONS) || defined(_CPPUNWIND)
  try {
    return body();
  } catch (const std::bad_alloc&) {
    return Status::error(ErrorCode::out_of_memory, "%s: out of memory", where);
  } catch (const std::length_error&) {
    return Status::error(ErrorCode::out_of_memory, "%s: out of memory (a size exceeds what a container can hold)",
                         where);
  }
#else
  static_cast<void>(where);
  return body();
#endif
}
}  // namespace detail

}  // namespace upe

// Propagate a failed Status to the caller.
#define UPE_TRY(expr)                   \
  do {                                  \
    ::upe::Status upe_try_s_ = (expr);  \
    if (!upe_try_s_) return upe_try_s_; \
  } while (0)
