// Reading trajectory files (the only file access of the trajectory code).
#include <fstream>
#include <sstream>

#include "sim/simulator.hpp"

namespace vn::sim {

Result<std::vector<PoseSample>> load_pose_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) {
    return fail(ErrorCode::kNotFound, "trajectory: cannot open file '{}'", path.string());
  }
  std::ostringstream text;
  text << in.rdbuf();
  auto samples = parse_pose_samples(text.str());
  if (!samples) {
    return fail(samples.error().code, "{}: {}", path.string(), samples.error().message);
  }
  return samples;
}

}  // namespace vn::sim
