// A counting replacement of the global allocation functions, so that tests can
// assert that per-frame calls (IK, retargeting) never allocate. It forwards to
// malloc / aligned_alloc and counts calls; nothing else changes for the rest of
// the test binary.
#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

#include "allocation_counter.hpp"

namespace upe_test {
namespace {
std::atomic<long> g_allocations{0};
std::atomic<long> g_fail_after{-1};  // < 0: never fail
}  // namespace
long allocation_count() { return g_allocations.load(std::memory_order_relaxed); }
void fail_allocations_after(long n) { g_fail_after.store(n, std::memory_order_relaxed); }
}  // namespace upe_test

namespace {
// True when this allocation must fail (failure injection).
bool injected_failure() {
  long left = upe_test::g_fail_after.load(std::memory_order_relaxed);
  while (left >= 0) {
    if (left == 0) return true;
    if (upe_test::g_fail_after.compare_exchange_weak(left, left - 1, std::memory_order_relaxed)) return false;
  }
  return false;
}
void* counted_alloc(std::size_t size) {
  upe_test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (injected_failure()) return nullptr;
  return std::malloc(size == 0 ? 1 : size);
}
void* counted_aligned_alloc(std::size_t size, std::size_t align) {
  upe_test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (injected_failure()) return nullptr;
  if (align < sizeof(void*)) align = sizeof(void*);
  const std::size_t rounded = (size + align - 1) / align * align;
  return std::aligned_alloc(align, rounded == 0 ? align : rounded);
}
}  // namespace

void* operator new(std::size_t size) {
  void* p = counted_alloc(size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* operator new[](std::size_t size) { return operator new(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept { return counted_alloc(size); }
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept { return counted_alloc(size); }
void* operator new(std::size_t size, std::align_val_t align) {
  void* p = counted_aligned_alloc(size, static_cast<std::size_t>(align));
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* operator new[](std::size_t size, std::align_val_t align) { return operator new(size, align); }
void* operator new(std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  return counted_aligned_alloc(size, static_cast<std::size_t>(align));
}
void* operator new[](std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  return counted_aligned_alloc(size, static_cast<std::size_t>(align));
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
