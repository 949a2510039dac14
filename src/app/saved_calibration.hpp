#pragma once
// The calibration the operator saved: `camchain.yaml` in the data dir (Kalibr format, written
// atomically by upload or the calibration runner). One reader for the service and `record`.

#include <filesystem>
#include <optional>
#include <vector>

#include "core/camera.hpp"
#include "core/result.hpp"

namespace vn::app {

/// The saved camchain's cameras (cam0 first), each marked as a real calibration; nullopt when the
/// data dir has no camchain.yaml. An unreadable or invalid file, or one without cameras, is an
/// error naming the file and the problem (the caller keeps what it had).
Result<std::optional<std::vector<CameraCalibration>>> load_saved_calibration(
    const std::filesystem::path& data_dir);

}  // namespace vn::app
