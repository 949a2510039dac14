// libFuzzer target: arbitrary bytes through the streaming parser, in chunks chosen by the input,
// and every valid frame through the typed decoder and back through the encoder.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "mavlink/codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vn::mavlink;
  if (size == 0) return 0;
  // The first byte picks a chunk size so split-frame paths are exercised too.
  const size_t chunk = 1 + data[0] % 64;
  std::span<const uint8_t> rest(data + 1, size - 1);
  Parser parser;
  uint64_t frames = 0;
  auto on_frame = [&](const Frame& f) {
    ++frames;
    if (f.len > kMaxPayloadLen) std::abort();
    for (size_t i = f.len; i < f.payload.size(); ++i) {
      if (f.payload[i] != 0) std::abort();  // zero-fill invariant
    }
    auto msg = decode(f);
    if (msg) {
      // Re-encoding a decoded message must give a frame the parser accepts with the same id.
      const auto bytes = encode(*msg, FrameHeader{f.seq, f.sysid, f.compid});
      Parser again;
      int n = 0;
      again.feed(bytes, [&](const Frame& g) {
        ++n;
        if (g.msgid != f.msgid) std::abort();
      });
      if (n != 1) std::abort();
    }
  };
  while (!rest.empty()) {
    const size_t n = rest.size() < chunk ? rest.size() : chunk;
    parser.feed(rest.first(n), on_frame);
    rest = rest.subspan(n);
  }
  if (parser.stats().frames_ok != frames) std::abort();
  return 0;
}
