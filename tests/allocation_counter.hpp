// Heap allocations made so far by this test binary (tests/allocation_counter.cpp
// replaces the global allocation functions with counting ones), so tests can
// prove that per-frame calls never allocate.
#pragma once

namespace upe_test {
long allocation_count();
}
