#pragma once
// Small file helpers for files the user owns (config, calibration): writes are atomic.

#include <filesystem>
#include <string>
#include <string_view>

#include "core/result.hpp"

namespace vn {

/// Writes `content` to `path` atomically: a temp file in the same directory, fsync, rename.
/// On any failure the old file (if any) is untouched and the temp file removed.
Status write_file_atomic(const std::filesystem::path& path, std::string_view content);

/// Reads a whole file.
Result<std::string> read_file(const std::filesystem::path& path);

}  // namespace vn
