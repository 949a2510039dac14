// TF-Luna: the framer on byte streams, the driver through a real pseudo-terminal.
#include <gtest/gtest.h>
#include <poll.h>

#include <memory>
#include <vector>

#include "rangefinder/tfluna_uart.hpp"
#include "unit/rangefinder/pty_helper.hpp"

namespace vn::rangefinder {
namespace {

std::vector<uint8_t> bytes_of(std::initializer_list<std::array<uint8_t, 9>> frames) {
  std::vector<uint8_t> v;
  for (const auto& f : frames) v.insert(v.end(), f.begin(), f.end());
  return v;
}

TEST(TfLunaParser, DecodesAFrame) {
  // 0x59 0x59, 345 cm, amplitude 1200, T raw 2248 → 2248/8 − 256 = 25 °C.
  const auto f = encode_tfluna_frame(345, 1200, 2248);
  EXPECT_EQ(f[2], 0x59);  // 345 = 0x0159 little-endian
  EXPECT_EQ(f[3], 0x01);
  TfLunaParser p;
  p.feed(f);
  auto frame = p.next();
  ASSERT_TRUE(frame);
  EXPECT_EQ(frame->distance_cm, 345);
  EXPECT_EQ(frame->amplitude, 1200);
  EXPECT_DOUBLE_EQ(frame->temperature_c, 25.0);
  EXPECT_TRUE(frame->signal_ok());
  EXPECT_FALSE(p.next());
}

TEST(TfLunaParser, ChecksumIsLowByteOfSum) {
  // Hand-computed: 59+59+E8+03+64+00+00+09 = 0x20A → 0x0A.
  const std::vector<uint8_t> f{0x59, 0x59, 0xE8, 0x03, 0x64, 0x00, 0x00, 0x09, 0x0A};
  TfLunaParser p;
  p.feed(f);
  auto frame = p.next();
  ASSERT_TRUE(frame);
  EXPECT_EQ(frame->distance_cm, 1000);
  EXPECT_EQ(frame->amplitude, 100);
  EXPECT_TRUE(frame->signal_ok());  // exactly 100 is the threshold, still usable
}

TEST(TfLunaParser, ResyncsAfterGarbageAndBadChecksums) {
  std::vector<uint8_t> stream{0x00, 0x59, 0x13, 0x59, 0x59, 0x01, 0x02};  // noise + fake header
  auto bad = encode_tfluna_frame(100, 500, 2248);
  bad[8] = static_cast<uint8_t>(bad[8] + 1);  // corrupted
  stream.insert(stream.end(), bad.begin(), bad.end());
  const auto good =
      bytes_of({encode_tfluna_frame(222, 800, 2248), encode_tfluna_frame(223, 800, 2248)});
  stream.insert(stream.end(), good.begin(), good.end());
  TfLunaParser p;
  // Fed in awkward pieces, as a UART delivers them.
  for (size_t i = 0; i < stream.size(); i += 4) {
    p.feed(std::span<const uint8_t>(stream.data() + i, std::min<size_t>(4, stream.size() - i)));
  }
  auto a = p.next();
  auto b = p.next();
  ASSERT_TRUE(a);
  ASSERT_TRUE(b);
  EXPECT_EQ(a->distance_cm, 222);
  EXPECT_EQ(b->distance_cm, 223);
  EXPECT_FALSE(p.next());
  EXPECT_GE(p.checksum_errors(), 1u);
  EXPECT_EQ(p.frames(), 2u);
}

TEST(TfLunaParser, AmplitudeValidity) {
  TfLunaParser p;
  p.feed(bytes_of({encode_tfluna_frame(300, 99, 2248), encode_tfluna_frame(300, 65535, 2248),
                   encode_tfluna_frame(300, 65534, 2248)}));
  EXPECT_FALSE(p.next()->signal_ok());
  EXPECT_FALSE(p.next()->signal_ok());
  EXPECT_TRUE(p.next()->signal_ok());
}

class TfLunaPtyTest : public ::testing::Test {
 protected:
  TfLunaUart make(std::shared_ptr<testing::Pty> pty, TfLunaOptions o = {}) {
    return TfLunaUart(
        [pty]() -> Result<std::unique_ptr<hal::SerialPort>> {
          auto p =
              hal::TermiosSerialPort::open(pty->slave_path, {.baud = 115200, .exclusive = false});
          if (!p) return tl::unexpected(p.error());
          return std::unique_ptr<hal::SerialPort>(std::move(*p));
        },
        clock_, o);
  }
  // Steps until a reading appears; the pty delivers what was written before the step.
  static void step_until_reading(RangeSensor& s, uint64_t count) {
    while (s.latest().reading_count < count) ASSERT_TRUE(s.step()) << s.latest().last_error;
  }
  FakeClock clock_{1'000'000'000};
};

TEST_F(TfLunaPtyTest, ReadsDistanceThroughPty) {
  auto pty = std::make_shared<testing::Pty>();
  auto s = make(pty);
  ASSERT_TRUE(s.step());  // opens the port; nothing sent yet
  EXPECT_EQ(s.latest().reading_count, 0u);
  const std::vector<uint8_t> garbage{0xFF, 0x59, 0x00, 0x42};
  ASSERT_TRUE(pty->send(garbage));
  ASSERT_TRUE(pty->send(encode_tfluna_frame(412, 900, 2248)));
  step_until_reading(s, 1);
  auto st = s.latest();
  ASSERT_TRUE(st.reading);
  EXPECT_TRUE(st.reading->valid);
  EXPECT_TRUE(st.fresh);
  EXPECT_TRUE(st.healthy);
  EXPECT_NEAR(st.reading->range_m, 4.12, 1e-9);
  EXPECT_DOUBLE_EQ(st.reading->min_range_m, 0.2);
  EXPECT_DOUBLE_EQ(st.reading->max_range_m, 8.0);
  // Stamped one 9-byte frame (781 µs at 115200) before the read returned.
  EXPECT_EQ(st.reading->t_sample_ns, 1'000'000'000 - 90 * kNsPerSec / 115200);
}

TEST_F(TfLunaPtyTest, EnforcesRangeAndAmplitude) {
  auto pty = std::make_shared<testing::Pty>();
  auto s = make(pty);
  ASSERT_TRUE(s.step());
  struct Case {
    uint16_t cm;
    uint16_t amp;
    bool valid;
  };
  const Case cases[] = {{19, 1000, false},  {20, 1000, true}, {800, 1000, true},
                        {801, 1000, false}, {300, 50, false}, {300, 65535, false}};
  uint64_t n = 0;
  for (const auto& c : cases) {
    ASSERT_TRUE(pty->send(encode_tfluna_frame(c.cm, c.amp, 2248)));
    step_until_reading(s, ++n);
    EXPECT_EQ(s.latest().reading->valid, c.valid) << c.cm << " cm amp " << c.amp;
  }
}

TEST_F(TfLunaPtyTest, StaleReadingIsReportedInvalid) {
  auto pty = std::make_shared<testing::Pty>();
  auto s = make(pty);
  ASSERT_TRUE(s.step());
  ASSERT_TRUE(pty->send(encode_tfluna_frame(150, 1000, 2248)));
  step_until_reading(s, 1);
  EXPECT_TRUE(s.latest().reading->valid);
  clock_.advance_ns(300'000'000);  // beyond the 250 ms stale limit
  auto st = s.latest();
  EXPECT_FALSE(st.fresh);
  ASSERT_TRUE(st.reading);
  EXPECT_FALSE(st.reading->valid);
  EXPECT_NEAR(st.reading->range_m, 1.5, 1e-9);  // the value is kept, only its validity is withdrawn
}

TEST_F(TfLunaPtyTest, SilenceIsATimeoutAndGarbageNeverAReading) {
  auto pty = std::make_shared<testing::Pty>();
  auto s = make(pty);
  ASSERT_TRUE(s.step());
  // Endless headers: 8 × 0x59 sums to 0x2C8, so the checksum byte 0x59 never matches.
  const std::vector<uint8_t> noise(300, 0x59);
  ASSERT_TRUE(pty->send(noise));
  clock_.advance_ns(250'000'000);
  Status last = ok();
  for (int i = 0; i < 5; ++i) last = s.step();
  ASSERT_FALSE(last);
  EXPECT_EQ(last.error().code, ErrorCode::kTimeout);
  EXPECT_EQ(s.latest().reading_count, 0u);
  EXPECT_GT(s.checksum_errors(), 0u);
  EXPECT_FALSE(s.latest().healthy);
}

TEST_F(TfLunaPtyTest, DeviceDisappearsAndComesBack) {
  // A USB-serial adapter unplugged (hang-up) and re-enumerated: the opener yields a new pty.
  auto first = std::make_shared<testing::Pty>();
  auto second = std::make_shared<testing::Pty>();
  int opens = 0;
  TfLunaUart s(
      [&]() -> Result<std::unique_ptr<hal::SerialPort>> {
        ++opens;
        const auto& path = opens == 1 ? first->slave_path : second->slave_path;
        auto p = hal::TermiosSerialPort::open(path, {.baud = 115200, .exclusive = false});
        if (!p) return tl::unexpected(p.error());
        return std::unique_ptr<hal::SerialPort>(std::move(*p));
      },
      clock_);
  ASSERT_TRUE(s.step());
  ASSERT_TRUE(first->send(encode_tfluna_frame(200, 1000, 2248)));
  step_until_reading(s, 1);
  first->close_master();
  auto gone = s.step();
  ASSERT_FALSE(gone);
  EXPECT_EQ(gone.error().code, ErrorCode::kIo);
  ASSERT_TRUE(second->send(encode_tfluna_frame(321, 1000, 2248)));
  step_until_reading(s, 2);
  EXPECT_EQ(opens, 2);
  EXPECT_NEAR(s.latest().reading->range_m, 3.21, 1e-9);
  EXPECT_TRUE(s.latest().healthy);
}

TEST_F(TfLunaPtyTest, ProbeListensAndNeverWrites) {
  auto pty = std::make_shared<testing::Pty>();
  auto s = make(pty);
  ASSERT_TRUE(pty->send(encode_tfluna_frame(200, 1000, 2248)));
  EXPECT_TRUE(s.probe());
  // Nothing came back out of the port towards the "sensor".
  pollfd pfd{pty->master, POLLIN, 0};
  EXPECT_EQ(::poll(&pfd, 1, 0), 0);
}

TEST_F(TfLunaPtyTest, ProbeRejectsAStreamThatIsNotTfLuna) {
  auto pty = std::make_shared<testing::Pty>();
  auto s = make(pty);
  // MAVLink v2 heartbeat-looking bytes: plenty of traffic, no TF-Luna frame.
  std::vector<uint8_t> other;
  for (int i = 0; i < 300; ++i) other.insert(other.end(), {0xFD, 0x09, 0x00, 0x00, 0x01});
  ASSERT_TRUE(pty->send(other));
  auto r = s.probe();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
}

}  // namespace
}  // namespace vn::rangefinder
