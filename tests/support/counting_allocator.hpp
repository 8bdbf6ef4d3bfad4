#pragma once
// Allocation counting for zero-allocation tests. Include in exactly ONE source file of a test
// program: it replaces the global operator new/delete and interposes malloc and friends
// (forwarding to glibc's __libc_* entry points; Eigen allocates with std::malloc, not new).
// Counting is per thread: only allocations made by the thread running CountAllocations' body are
// counted, so the background threads of DDS and the like do not disturb a measurement.
#include <atomic>
#include <cerrno>
#include <cstddef>
#include <cstdlib>
#include <functional>
#include <new>

namespace attractor::testing {

struct AllocationCounts {
  long news = 0;     ///< operator new calls (each also counts one malloc)
  long mallocs = 0;  ///< malloc / calloc / realloc / aligned allocations
};

namespace counting_internal {
inline thread_local bool t_counting = false;
inline std::atomic<long> g_news{0};
inline std::atomic<long> g_mallocs{0};
inline void CountNew() {
  if (t_counting) g_news.fetch_add(1, std::memory_order_relaxed);
}
inline void CountMalloc() {
  if (t_counting) g_mallocs.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace counting_internal

/// Runs body on this thread with counting on and returns the allocations it made.
inline AllocationCounts CountAllocations(const std::function<void()>& body) {
  using namespace counting_internal;
  g_news = 0;
  g_mallocs = 0;
  t_counting = true;
  body();
  t_counting = false;
  return {g_news.load(), g_mallocs.load()};
}

}  // namespace attractor::testing

extern "C" {
void* __libc_malloc(size_t size);
void* __libc_calloc(size_t count, size_t size);
void* __libc_realloc(void* ptr, size_t size);
void* __libc_memalign(size_t alignment, size_t size);
void __libc_free(void* ptr);

void* malloc(size_t size) noexcept {
  attractor::testing::counting_internal::CountMalloc();
  return __libc_malloc(size);
}
void* calloc(size_t count, size_t size) noexcept {
  attractor::testing::counting_internal::CountMalloc();
  return __libc_calloc(count, size);
}
void* realloc(void* ptr, size_t size) noexcept {
  attractor::testing::counting_internal::CountMalloc();
  return __libc_realloc(ptr, size);
}
void* aligned_alloc(size_t alignment, size_t size) noexcept {
  attractor::testing::counting_internal::CountMalloc();
  return __libc_memalign(alignment, size);
}
void* memalign(size_t alignment, size_t size) noexcept {
  attractor::testing::counting_internal::CountMalloc();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, size_t alignment, size_t size) noexcept {
  attractor::testing::counting_internal::CountMalloc();
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
void free(void* ptr) noexcept { __libc_free(ptr); }
}

namespace attractor::testing::counting_internal {
inline void* CountedNew(std::size_t size) {
  CountNew();
  void* p = std::malloc(size == 0 ? 1 : size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
inline void* CountedAlignedNew(std::size_t size, std::align_val_t alignment) {
  CountNew();
  const auto al = static_cast<std::size_t>(alignment);
  void* p = std::aligned_alloc(al, ((size == 0 ? 1 : size) + al - 1) / al * al);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
inline void* CountedNewNoThrow(std::size_t size) noexcept {
  try {
    return CountedNew(size);
  } catch (...) {
    return nullptr;
  }
}
}  // namespace attractor::testing::counting_internal

void* operator new(std::size_t size) {
  return attractor::testing::counting_internal::CountedNew(size);
}
void* operator new[](std::size_t size) {
  return attractor::testing::counting_internal::CountedNew(size);
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return attractor::testing::counting_internal::CountedNewNoThrow(size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return attractor::testing::counting_internal::CountedNewNoThrow(size);
}
void* operator new(std::size_t size, std::align_val_t al) {
  return attractor::testing::counting_internal::CountedAlignedNew(size, al);
}
void* operator new[](std::size_t size, std::align_val_t al) {
  return attractor::testing::counting_internal::CountedAlignedNew(size, al);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
