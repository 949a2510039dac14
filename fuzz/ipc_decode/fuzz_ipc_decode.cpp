// libFuzzer target: arbitrary bytes as an IPC v1 message body. A body the strict decoder
// accepts must re-encode and decode to a message of the same type whose encoding is stable.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "shim/ipc.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vn::shim;
  auto msg = decode(std::span<const uint8_t>(data, size));
  if (!msg) {
    if (msg.error().message.empty()) std::abort();  // refusals must say why
    return 0;
  }
  auto bytes = encode(*msg);
  if (!bytes) return 0;  // e.g. a decoded string too long to send back is refused, not crashed
  auto again = decode(*bytes);
  if (!again || again->index() != msg->index() || type_name(*again) != type_name(*msg))
    std::abort();
  auto bytes2 = encode(*again);
  if (!bytes2 || *bytes2 != *bytes) std::abort();
  return 0;
}
