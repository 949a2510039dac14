#pragma once
// The sensors of a real vehicle (DESIGN §2, §8; issues 5 and 7): autodetect, then the configured
// or detected camera, companion rangefinder and IMU, each built with its real driver. The device
// seams (device tree, QUERYCAP, I2C and serial openers) come in through the options so tests
// build a fake /dev with chip models.

#include "app/service.hpp"
#include "autodetect/detect.hpp"
#include "core/config.hpp"
#include "core/result.hpp"
#include "core/time.hpp"

namespace vn::app {

/// How the hardware is reached.
struct HardwareSourceOptions {
  autodetect::DetectOptions
      detect;                   ///< probing seams; its open_i2c / open_serial also open drivers
  const Clock* clock{nullptr};  ///< driver clock (default: monotonic)
  bool probe_uart{true};  ///< listen (never write) on UARTs for a TF-Luna; the FC port is excluded
  /// Camera factory for a device path (default: V4L2, or libcamera for camera.bus csi when built).
  std::function<std::unique_ptr<capture::CameraSource>(const CameraConfig&, const std::string&)>
      make_camera;
};

/// Builds the sources for `config` on this machine. A configured device that cannot be opened is
/// not fatal (the pipeline runs without it and the problem is listed in `problems`), except the
/// camera: without one there is nothing to estimate from.
Result<ServiceSources> make_hardware_sources(const Config& config,
                                             HardwareSourceOptions options = {});

}  // namespace vn::app
