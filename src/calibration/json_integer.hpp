#pragma once
// Reading a JSON integer into a C++ integer type without a cast nlohmann would do blindly.

#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string_view>

#include "core/result.hpp"

namespace vn::calibration {

/// value as T when it is a JSON integer within T's range. A float (3.5, 1e300) is refused, never
/// cast (a cast out of range is undefined behaviour), and an unsigned value above T's maximum
/// does not wrap. Errors name the field as `where` ("bundle.frames[0].t_ns").
template <typename T>
Result<T> json_integer(const nlohmann::json& value, std::string_view where) {
  if (!value.is_number_integer()) {
    return fail(ErrorCode::kInvalidArgument, "{}: missing or not an integer", where);
  }
  const bool fits =
      value.is_number_unsigned()
          ? value.get<uint64_t>() <= static_cast<uint64_t>(std::numeric_limits<T>::max())
          : value.get<int64_t>() >= std::numeric_limits<T>::min() &&
                value.get<int64_t>() <= std::numeric_limits<T>::max();
  if (!fits) return fail(ErrorCode::kOutOfRange, "{}: {} is out of range", where, value.dump());
  return static_cast<T>(value.get<int64_t>());
}

/// object[key] as T under json_integer's rules; a missing key (or an `object` that is not one:
/// nlohmann's find() then finds nothing) is refused as "missing". Errors name the field `where`.
template <typename T>
Result<T> json_integer_field(const nlohmann::json& object, const char* key,
                             std::string_view where) {
  static const nlohmann::json missing;  // null, not an integer: refused by json_integer
  const auto it = object.find(key);
  return json_integer<T>(it == object.end() ? missing : *it, where);
}

}  // namespace vn::calibration
