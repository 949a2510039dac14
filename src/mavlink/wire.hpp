#pragma once
// Little-endian field access for MAVLink/MSP payloads (the wire is LE; so are our targets).

#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace vn::mavlink::wire {

static_assert(std::endian::native == std::endian::little,
              "MAVLink payloads are memcpy'd; add byte swapping for a big-endian target");

/// Writes one scalar at p.
template <class T>
inline void put(uint8_t* p, const T& v) {
  std::memcpy(p, &v, sizeof(T));
}
/// Writes an array's elements back to back at p.
template <class T, size_t N>
inline void put(uint8_t* p, const std::array<T, N>& v) {
  std::memcpy(p, v.data(), sizeof(T) * N);
}
/// Reads one scalar from p.
template <class T>
inline void get(const uint8_t* p, T& v) {
  std::memcpy(&v, p, sizeof(T));
}
/// Reads an array from p.
template <class T, size_t N>
inline void get(const uint8_t* p, std::array<T, N>& v) {
  std::memcpy(v.data(), p, sizeof(T) * N);
}

}  // namespace vn::mavlink::wire
