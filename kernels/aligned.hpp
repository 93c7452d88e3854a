// Arrays that start on a 64-byte cache line. glibc returns large blocks (mmap'd, above its
// threshold) 16 bytes past a page, so without this every 512-bit access of the integrator's
// layer pass to positions, velocities and spins straddles two lines (docs/performance.md).
#pragma once

#include <cstddef>
#include <new>
#include <vector>

#include "vec3.hpp"

namespace hf {

template <class T, std::size_t kAlign = 64>
struct CacheAligned {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = CacheAligned<U, kAlign>;
  };
  CacheAligned() = default;
  template <class U>
  CacheAligned(const CacheAligned<U, kAlign>&) noexcept {}  // NOLINT: allocator rebinding
  T* allocate(std::size_t n) {
    return static_cast<T*>(::operator new (n * sizeof(T), std::align_val_t{kAlign}));
  }
  // The unsized form: clang declares the sized aligned delete only with -fsized-deallocation.
  void deallocate(T* p, std::size_t) noexcept { ::operator delete (p, std::align_val_t{kAlign}); }
  friend bool operator==(const CacheAligned&, const CacheAligned&) { return true; }
};

// The grains' Vec3 state (positions, velocities, spins, forces, torques, reference positions).
using Vec3Array = std::vector<Vec3, CacheAligned<Vec3>>;

}  // namespace hf
