#include "vio/engine.hpp"

#include <utility>

namespace vn::vio {

struct VioEngine::Impl {
  VioOptions options;
  CameraCalibration camera;
  int reset_counter{0};
};

Result<VioEngine> VioEngine::create(const VioOptions& options, const CameraCalibration& camera) {
  if (camera.fx <= 0.0 || camera.fy <= 0.0) {
    return fail(ErrorCode::kInvalidArgument, "vio camera: focal length must be > 0, got {} {}",
                camera.fx, camera.fy);
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->camera = camera;
  return VioEngine(std::move(impl));
}

VioEngine::VioEngine(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VioEngine::VioEngine(VioEngine&&) noexcept = default;
VioEngine& VioEngine::operator=(VioEngine&&) noexcept = default;
VioEngine::~VioEngine() = default;

void VioEngine::add_imu(const ImuSample& /*sample*/) {}
void VioEngine::add_range(const RangeReading& /*reading*/) {}
std::optional<VioEstimate> VioEngine::add_frame(const Frame& /*frame*/) {
  return std::nullopt;
}
std::optional<VioEstimate> VioEngine::add_tracked(const TrackedFrame& /*tracked*/) {
  return std::nullopt;
}
void VioEngine::reset() {
  ++impl_->reset_counter;
}
int VioEngine::reset_counter() const {
  return impl_->reset_counter;
}

}  // namespace vn::vio
