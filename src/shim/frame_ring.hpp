#pragma once
// The IPC v1 frame ring: POSIX shared memory with N slots, each a header (u64 seq, u32 width,
// height, stride, format, u64 ts_ns, u32 payload size) + pixels, written under a per-slot seqlock
// so a reader never returns a torn frame. One writer (the service), any number of readers.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/result.hpp"
#include "shim/ipc.hpp"

namespace vn::shim {

/// A frame's metadata as stored in a slot.
struct RingFrameInfo {
  uint64_t seq{0};                          ///< writer's sequence number (0 is the first frame)
  uint32_t slot{0};                         ///< slot index it was read from / written to
  uint32_t width{0};                        ///< [px]
  uint32_t height{0};                       ///< [px]
  uint32_t stride{0};                       ///< bytes per row
  PixelFormat format{PixelFormat::kGray8};  ///< pixel format
  int64_t ts_ns{0};                         ///< exposure time, monotonic [ns]
  uint32_t payload_size{0};                 ///< bytes of pixels
};

/// Maps a named shared-memory object; unmaps on destruction.
class ShmMapping {
 public:
  ShmMapping() = default;
  ShmMapping(ShmMapping&& other) noexcept;
  ShmMapping& operator=(ShmMapping&& other) noexcept;
  ShmMapping(const ShmMapping&) = delete;
  ShmMapping& operator=(const ShmMapping&) = delete;
  ~ShmMapping();

  [[nodiscard]] uint8_t* data() const { return data_; }
  [[nodiscard]] std::size_t size() const { return size_; }
  /// Creates (exclusive) and maps read-write; the name is unlinked when this mapping dies.
  static Result<ShmMapping> create(const std::string& name, std::size_t size);
  /// Maps an existing object (read-only: readers never store into the ring).
  static Result<ShmMapping> open_readonly(const std::string& name);

 private:
  uint8_t* data_{nullptr};
  std::size_t size_{0};
  std::string unlink_name_;
};

/// Bytes of shared memory a ring of this shape occupies.
std::size_t ring_bytes(uint32_t slot_count, uint32_t slot_size);

/// The service's side: creates the ring and publishes frames.
class FrameRingWriter {
 public:
  /// Creates shm object `name` ("/vn-ring-123") with slot_count slots of slot_size pixel bytes.
  static Result<FrameRingWriter> create(const std::string& name, uint32_t slot_count,
                                        uint32_t slot_size);
  /// Copies a frame into the next slot and returns where it went (seq and slot for frame_ready).
  /// Fails (and writes nothing) when the pixels do not fit a slot or the shape is inconsistent.
  Result<RingFrameInfo> write(uint32_t width, uint32_t height, uint32_t stride, PixelFormat format,
                              int64_t ts_ns, std::span<const uint8_t> pixels);

  [[nodiscard]] const std::string& name() const { return name_; }
  [[nodiscard]] uint32_t slot_count() const { return slot_count_; }
  [[nodiscard]] uint32_t slot_size() const { return slot_size_; }

 private:
  ShmMapping map_;
  std::string name_;
  uint32_t slot_count_{0};
  uint32_t slot_size_{0};
  uint64_t next_seq_{0};
};

/// The engine's side: reads frames without ever returning a torn one.
class FrameRingReader {
 public:
  /// Maps ring `name` and checks its header against the expected shape from the command line.
  static Result<FrameRingReader> open(const std::string& name, uint32_t slot_count,
                                      uint32_t slot_size);
  /// Reads the frame `seq` from `slot` into `pixels`. kNotFound when the slot already holds a
  /// different frame (the writer lapped the reader), kUnavailable when the writer kept the slot
  /// busy through every retry. Never returns a mix of two frames.
  Result<RingFrameInfo> read_slot(uint32_t slot, uint64_t seq, std::vector<uint8_t>& pixels) const;
  /// Reads the newest published frame if its seq is >= min_seq (a slow reader skips straight to
  /// the newest); nullopt when nothing that new was published.
  Result<std::optional<RingFrameInfo>> read_latest(uint64_t min_seq,
                                                   std::vector<uint8_t>& pixels) const;
  /// Number of frames published so far (newest seq + 1), 0 when none.
  [[nodiscard]] uint64_t published() const;

 private:
  ShmMapping map_;
  uint32_t slot_count_{0};
  uint32_t slot_size_{0};
};

}  // namespace vn::shim
