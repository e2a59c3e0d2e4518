// Heap allocations made so far by this test binary (tests/allocation_counter.cpp
// replaces the global allocation functions with counting ones), so tests can
// prove that per-frame calls never allocate.
#pragma once

namespace upe_test {
long allocation_count();
// Failure injection for out-of-memory tests: after `n` more allocations
// succeed, every allocation fails (operator new throws std::bad_alloc, the
// nothrow forms return null) until this is called with n < 0 (the default).
void fail_allocations_after(long n);
}  // namespace upe_test
