// libFuzzer target: arbitrary text as the API's calibration bundle (JSON + base64 + PNG). The
// JSON/base64 decoder runs on everything; an accepted bundle then goes through the runner's real
// PNG decode and the detector (intrinsics-only, nothing written: RunnerOptions::data_dir empty).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "calibration/runner.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vn::calibration;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto bundle = parse_bundle_json(text);
  if (!bundle) {
    if (bundle.error().message.empty()) std::abort();
    return 0;
  }
  // Base64 must round-trip: what the decoder accepted re-encodes to the same payload text.
  for (const auto& f : bundle->frames) {
    auto back = base64_decode(base64_encode(f.png));
    if (!back || *back != f.png) std::abort();
  }
  if (bundle->frames.size() > 4) bundle->frames.resize(4);  // bound the detector's work per input
  RunnerOptions options;
  options.estimate_timeshift = false;
  auto result = run_calibration(*bundle, options, nullptr);
  if (!result && result.error().message.empty()) std::abort();
  if (result && !result->camchain_path.empty()) std::abort();  // no data dir: must not write
  return 0;
}
