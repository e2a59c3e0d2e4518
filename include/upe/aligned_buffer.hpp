// Owning, move-only, 64-byte aligned storage for packed weights and scratch.
// Allocated at load / context creation, never on the per-frame path.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <new>

namespace upe {

template <class T>
class AlignedBuffer {
 public:
  static constexpr std::size_t kAlignment = 64;

  AlignedBuffer() = default;
  AlignedBuffer(const AlignedBuffer&) = delete;
  AlignedBuffer& operator=(const AlignedBuffer&) = delete;
  AlignedBuffer(AlignedBuffer&& o) noexcept : data_(o.data_), size_(o.size_) {
    o.data_ = nullptr;
    o.size_ = 0;
  }
  AlignedBuffer& operator=(AlignedBuffer&& o) noexcept {
    if (this != &o) {
      release();
      data_ = o.data_;
      size_ = o.size_;
      o.data_ = nullptr;
      o.size_ = 0;
    }
    return *this;
  }
  ~AlignedBuffer() { release(); }

  // Zero-filled; returns false when the allocation fails or its size does not
  // fit (more than PTRDIFF_MAX bytes once rounded up): no exception escapes.
  [[nodiscard]] bool allocate(std::size_t count) {
    release();
    if (count == 0) return true;
    constexpr std::size_t kMaxBytes = static_cast<std::size_t>(PTRDIFF_MAX) - kAlignment;
    if (count > kMaxBytes / sizeof(T)) return false;
    const std::size_t bytes = (count * sizeof(T) + kAlignment - 1) / kAlignment * kAlignment;
    void* p = ::operator new(bytes, std::align_val_t(kAlignment), std::nothrow);
    if (p == nullptr) return false;
    std::memset(p, 0, bytes);
    data_ = static_cast<T*>(p);
    size_ = count;
    return true;
  }

  [[nodiscard]] T* data() { return data_; }
  [[nodiscard]] const T* data() const { return data_; }
  [[nodiscard]] std::size_t size() const { return size_; }

 private:
  void release() {
    if (data_ != nullptr) ::operator delete(data_, std::align_val_t(kAlignment), std::nothrow);
    data_ = nullptr;
    size_ = 0;
  }
  T* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace upe
