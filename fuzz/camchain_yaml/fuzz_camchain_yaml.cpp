// libFuzzer target: arbitrary text as a Kalibr camchain. A chain the parser accepts is valid, so
// it must serialise, and the written text must parse back to the same number of cameras.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "calibration/camchain.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vn::calibration;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  CamchainWarnings warnings;
  auto chain = parse_camchain(text, &warnings);
  if (!chain) {
    if (chain.error().message.empty()) std::abort();
    return 0;
  }
  if (!validate_camchain(*chain, nullptr)) std::abort();  // parse promised a validated chain
  auto yaml = write_camchain(*chain);
  if (!yaml) std::abort();
  auto again = parse_camchain(*yaml, nullptr);
  if (!again || again->cameras.size() != chain->cameras.size()) std::abort();
  return 0;
}
