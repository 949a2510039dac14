#pragma once
// Test helper: fills every field of a message with deterministic non-trivial values.

#include <array>
#include <cstdint>
#include <random>
#include <type_traits>

#include "mavlink/generated/messages.hpp"

namespace vn::mavlink::testing {

template <class T>
T random_value(std::mt19937_64& rng) {
  if constexpr (std::is_same_v<T, char>) {
    return static_cast<char>('a' + static_cast<int>(rng() % 26));
  } else if constexpr (std::is_floating_point_v<T>) {
    std::uniform_real_distribution<T> d(T(-1000), T(1000));
    return d(rng);
  } else {
    // Non-zero so truncation never hides a field.
    T v = static_cast<T>(rng());
    return v == T(0) ? T(1) : v;
  }
}

/// Sets every field (every array element) of m to a value derived from seed.
template <class M>
void fill(M& m, uint64_t seed) {
  std::mt19937_64 rng(seed);
  for_each_field(m, [&](const FieldInfo&, auto& member) {
    using V = std::remove_reference_t<decltype(member)>;
    if constexpr (requires { member.size(); }) {
      for (auto& e : member) e = random_value<typename V::value_type>(rng);
    } else {
      member = random_value<V>(rng);
    }
  });
}

}  // namespace vn::mavlink::testing
