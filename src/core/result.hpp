#pragma once
// Errors as values: every fallible call returns Result<T>; library code never exits.

#include <fmt/format.h>

#include <string>
#include <string_view>
#include <tl/expected.hpp>
#include <utility>

namespace vn {

/// Broad class of an error, so callers can branch without parsing messages.
enum class ErrorCode {
  kInvalidArgument,  ///< caller passed something malformed (config field, CLI value, bad frame)
  kNotFound,         ///< file, device or registry entry missing
  kIo,               ///< the OS refused a read/write/open
  kParse,            ///< bytes or text that do not decode
  kUnavailable,      ///< resource exists but cannot serve now (device busy, engine not built)
  kTimeout,          ///< a wait ran out
  kOutOfRange,       ///< a number outside its allowed range
  kInternal,         ///< a broken invariant in our own code
};

/// Short lower-case name of an error code, for messages and JSON.
std::string_view to_string(ErrorCode code);

/// An error: its class plus a message that names the offending thing.
struct Error {
  ErrorCode code{ErrorCode::kInternal};
  std::string message;

  /// "invalid_argument: camera.fps: must be in [1, 240], got 500"
  [[nodiscard]] std::string describe() const;
};

/// Value or Error.
template <class T>
using Result = tl::expected<T, Error>;

/// Success or Error, for calls with no value.
using Status = tl::expected<void, Error>;

/// Builds an unexpected Error with a fmt-formatted message: `return fail(ErrorCode::kIo, ...)`.
template <class... Args>
[[nodiscard]] tl::unexpected<Error> fail(ErrorCode code, fmt::format_string<Args...> format,
                                         Args&&... args) {
  return tl::unexpected<Error>(Error{code, fmt::format(format, std::forward<Args>(args)...)});
}

/// The success value of a Status.
inline Status ok() { return {}; }

}  // namespace vn
