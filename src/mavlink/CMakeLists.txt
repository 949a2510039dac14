vn_module(mavlink
  SOURCES generated/messages.cpp crc.cpp codec.cpp link.cpp frames.cpp encoders.cpp
          clock_align.cpp router.cpp params.cpp sim_fc.cpp msp/msp.cpp
  DEPS vn_core vn_hal fmt::fmt tl::expected Threads::Threads)
