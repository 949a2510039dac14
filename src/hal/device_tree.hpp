#pragma once
// Filesystem access rooted at a configurable path, so tests build a fake /dev, /sys and /etc in
// a temporary directory and production uses "/".

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/result.hpp"

namespace vn::hal {

/// Resolves absolute system paths ("/dev/video0") under a root directory.
class DeviceTree {
 public:
  /// `root` "/" for the real system, a temp dir in tests.
  explicit DeviceTree(std::filesystem::path root = "/") : root_(std::move(root)) {}

  /// The host path for a system path: "/dev/video0" → root/dev/video0.
  [[nodiscard]] std::filesystem::path resolve(std::string_view system_path) const;
  /// The system path for a host path under the root (inverse of resolve); nullopt if outside.
  [[nodiscard]] std::optional<std::string> to_system(const std::filesystem::path& host) const;
  /// The host path to open for a system path: symlinks followed inside the root, then resolved.
  [[nodiscard]] std::filesystem::path host_path(std::string_view system_path) const;
  /// True when the path exists (following symlinks inside the root).
  [[nodiscard]] bool exists(std::string_view system_path) const;
  /// Whole file contents (kNotFound when absent).
  [[nodiscard]] Result<std::string> read_text(std::string_view system_path) const;
  /// First line, trailing whitespace stripped (sysfs attributes).
  [[nodiscard]] Result<std::string> read_line(std::string_view system_path) const;
  /// System paths of the entries of a directory whose names start with `prefix`, sorted
  /// naturally (video2 before video10). Empty if the directory is absent.
  [[nodiscard]] std::vector<std::string> list(std::string_view system_dir,
                                              std::string_view prefix = "") const;
  /// The system path a (possibly symlinked) path finally names, resolved inside the root, so
  /// "/dev/serial0" → "/dev/ttyAMA0". Falls back to the lexically normal path when absent.
  [[nodiscard]] std::string canonical(std::string_view system_path) const;
  /// The root directory.
  [[nodiscard]] const std::filesystem::path& root() const { return root_; }

 private:
  std::filesystem::path root_;
};

}  // namespace vn::hal
