#include "app/saved_calibration.hpp"

#include "calibration/camchain.hpp"
#include "core/fs.hpp"

namespace vn::app {

Result<std::optional<std::vector<CameraCalibration>>> load_saved_calibration(
    const std::filesystem::path& data_dir) {
  const auto path = data_dir / "camchain.yaml";
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return std::optional<std::vector<CameraCalibration>>();
  auto text = read_file(path);
  if (!text) return fail(text.error().code, "{}: {}", path.string(), text.error().message);
  calibration::CamchainWarnings warnings;
  auto chain = calibration::parse_camchain(*text, &warnings);
  if (!chain) return fail(chain.error().code, "{}: {}", path.string(), chain.error().message);
  if (chain->cameras.empty()) {
    return fail(ErrorCode::kInvalidArgument, "{}: no cameras", path.string());
  }
  std::vector<CameraCalibration> cams;
  for (const auto& c : chain->cameras) {
    cams.push_back(c.calibration);
    cams.back().placeholder = false;
  }
  return std::optional<std::vector<CameraCalibration>>(std::move(cams));
}

}  // namespace vn::app
