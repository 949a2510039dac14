// libFuzzer target: arbitrary bytes through the streaming MSP v2 parser in chunks chosen by the
// input; every frame it accepts must re-encode to the same bytes and parse again as one frame.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "mavlink/msp/msp.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vn::mavlink::msp;
  if (size == 0) return 0;
  // The first byte picks a chunk size so split-frame paths are exercised too.
  const size_t chunk = 1 + data[0] % 64;
  std::span<const uint8_t> rest(data + 1, size - 1);
  Parser parser;
  uint64_t frames = 0;
  auto on_frame = [&](const Frame& f) {
    ++frames;
    if (f.payload.size() > 1024) std::abort();
    const auto bytes = encode(f);
    Parser again;
    int n = 0;
    again.feed(bytes, [&](const Frame& g) {
      ++n;
      if (g.cmd != f.cmd || g.flag != f.flag || g.direction != f.direction ||
          g.payload != f.payload)
        std::abort();
    });
    if (n != 1 || again.stats().bytes_discarded != 0) std::abort();
  };
  uint64_t fed = 0;
  while (!rest.empty()) {
    const size_t n = rest.size() < chunk ? rest.size() : chunk;
    parser.feed(rest.first(n), on_frame);
    fed += n;
    rest = rest.subspan(n);
  }
  const auto& st = parser.stats();
  if (st.frames_ok != frames || st.bytes_discarded > fed) std::abort();
  return 0;
}
