// libFuzzer target: arbitrary text as the service config. An accepted config's effective YAML
// (to_yaml) must parse back and print identically (the reload path relies on the round trip).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "core/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto config = vn::parse_config(text);
  if (!config) {
    if (config.error().message.empty()) std::abort();
    return 0;
  }
  (void)vn::validate(*config);
  const auto yaml = vn::to_yaml(*config);
  auto again = vn::parse_config(yaml);
  if (!again || vn::to_yaml(*again) != yaml) std::abort();
  return 0;
}
