#include <gtest/gtest.h>

#include <array>

#include "hal/fake_i2c_bus.hpp"

namespace vn::hal {
namespace {

TEST(FakeI2cBus, AbsentAddressNacks) {
  FakeI2cBus bus;
  auto r = read_reg8(bus, 0x42, 0x00);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kNotFound);
  EXPECT_NE(r.error().message.find("0x42"), std::string::npos);
}

TEST(FakeI2cBus, EightBitRegistersAutoIncrement) {
  FakeI2cBus bus;
  auto dev = std::make_shared<RegisterDevice>(1);
  dev->set(0x10, 0xAA);
  dev->set(0x11, 0xBB);
  bus.attach(0x20, dev);
  std::array<uint8_t, 2> out{};
  ASSERT_TRUE(read_regs8(bus, 0x20, 0x10, out));
  EXPECT_EQ(out[0], 0xAA);
  EXPECT_EQ(out[1], 0xBB);
  ASSERT_TRUE(write_reg8(bus, 0x20, 0x30, 0x5A));
  EXPECT_EQ(dev->get(0x30), 0x5A);
  ASSERT_EQ(dev->write_log().size(), 1u);
  EXPECT_EQ(bus.write_count(0x20), 1u);
}

TEST(FakeI2cBus, SixteenBitRegistersMsbFirst) {
  FakeI2cBus bus;
  auto dev = std::make_shared<RegisterDevice>(2);
  dev->set(0x010F, 0xEA);
  dev->set(0x0110, 0xCC);
  bus.attach(0x29, dev);
  auto id = read_reg16_u16(bus, 0x29, 0x010F);
  ASSERT_TRUE(id) << id.error().describe();
  EXPECT_EQ(*id, 0xEACC);
  // A one-byte register address is a protocol error on a 16-bit device.
  auto bad = read_reg8(bus, 0x29, 0x0F);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kIo);
}

TEST(FakeI2cBus, HooksModelBehaviour) {
  FakeI2cBus bus;
  auto dev = std::make_shared<RegisterDevice>(1);
  int reads = 0;
  dev->set_read_hook(0x01, [&](uint16_t) { return static_cast<uint8_t>(++reads); });
  uint8_t seen = 0;
  dev->set_write_hook(0x00, [&](uint16_t, uint8_t v) { seen = v; });
  bus.attach(0x62, dev);
  EXPECT_EQ(*read_reg8(bus, 0x62, 0x01), 1);
  EXPECT_EQ(*read_reg8(bus, 0x62, 0x01), 2);
  ASSERT_TRUE(write_reg8(bus, 0x62, 0x00, 0x04));
  EXPECT_EQ(seen, 0x04);
}

TEST(FakeI2cBus, InjectedTimeoutsThenRecovery) {
  FakeI2cBus bus;
  auto dev = std::make_shared<RegisterDevice>(1);
  dev->set(0x00, 0x1E);
  bus.attach(0x18, dev);
  bus.inject_failures(0x18, 2, ErrorCode::kTimeout);
  EXPECT_EQ(read_reg8(bus, 0x18, 0x00).error().code, ErrorCode::kTimeout);
  EXPECT_EQ(read_reg8(bus, 0x18, 0x00).error().code, ErrorCode::kTimeout);
  EXPECT_EQ(*read_reg8(bus, 0x18, 0x00), 0x1E);
  EXPECT_EQ(bus.transfer_count(0x18), 3u);
}

TEST(FakeI2cBus, DisappearAndReappear) {
  FakeI2cBus bus;
  auto dev = std::make_shared<RegisterDevice>(1);
  dev->set(0x00, 0x0F);
  bus.attach(0x68, dev);
  EXPECT_TRUE(read_reg8(bus, 0x68, 0x00));
  bus.set_present(0x68, false);
  EXPECT_EQ(read_reg8(bus, 0x68, 0x00).error().code, ErrorCode::kNotFound);
  bus.set_present(0x68, true);
  EXPECT_EQ(*read_reg8(bus, 0x68, 0x00), 0x0F);
}

}  // namespace
}  // namespace vn::hal

#include <filesystem>
#include <fstream>

namespace vn::hal {
namespace {

// The real i2c-dev bus can only be exercised on its error paths here (no I2C adapter).
TEST(LinuxI2cBus, MissingDeviceIsNotFound) {
  auto bus = LinuxI2cBus::open("/nonexistent/i2c-9");
  ASSERT_FALSE(bus);
  EXPECT_EQ(bus.error().code, ErrorCode::kNotFound);
  EXPECT_NE(bus.error().message.find("/nonexistent/i2c-9"), std::string::npos);
}

TEST(LinuxI2cBus, NonAdapterRefusesTheTransfer) {
  const auto p = std::filesystem::temp_directory_path() / "vn_not_an_i2c_adapter";
  std::ofstream(p) << "x";
  auto bus = LinuxI2cBus::open(p.string());
  ASSERT_TRUE(bus) << bus.error().describe();
  auto r = read_reg8(**bus, 0x29, 0x00);  // I2C_RDWR on a regular file: ENOTTY
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kIo);
  EXPECT_NE(r.error().message.find("0x29"), std::string::npos);
  std::filesystem::remove(p);
}

}  // namespace
}  // namespace vn::hal
