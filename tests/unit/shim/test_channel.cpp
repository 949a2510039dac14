#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "shim/channel.hpp"

namespace vn::shim {
namespace {

std::string temp_socket(const char* tag) {
  return (std::filesystem::temp_directory_path() /
          fmt::format("vn-test-{}-{}.sock", tag, ::getpid()))
      .string();
}

Message receive_one(Channel& ch) {
  for (int i = 0; i < 1000; ++i) {  // liveness bound, not a timing assertion
    auto r = ch.receive(10);
    EXPECT_TRUE(r) << (r ? "" : r.error().message);
    if (r && *r) return **r;
  }
  ADD_FAILURE() << "no message";
  return Shutdown{};
}

class ChannelKinds : public ::testing::TestWithParam<SocketKind> {};

TEST_P(ChannelKinds, PairCarriesMessagesInOrder) {
  auto pair = Channel::make_pair(GetParam());
  ASSERT_TRUE(pair);
  auto& [a, b] = *pair;
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(a.send(Imu{i, {0, 0, 0}, {0, 0, 9.8}}));
  ASSERT_TRUE(a.send(Log{"info", std::string(100000, 'z')}));  // spans several stream reads
  for (int i = 0; i < 50; ++i) {
    auto m = receive_one(b);
    ASSERT_TRUE(std::holds_alternative<Imu>(m));
    EXPECT_EQ(std::get<Imu>(m).ts_us, i);
  }
  auto big = receive_one(b);
  ASSERT_TRUE(std::holds_alternative<Log>(big));
  EXPECT_EQ(std::get<Log>(big).msg.size(), 100000u);
  auto none = b.receive(0);
  ASSERT_TRUE(none);
  EXPECT_FALSE(none->has_value());
}

TEST_P(ChannelKinds, DecodeErrorLeavesChannelUsable) {
  auto pair = Channel::make_pair(GetParam());
  ASSERT_TRUE(pair);
  auto& [a, b] = *pair;
  ASSERT_TRUE(a.send_raw({0xc1}));
  ASSERT_TRUE(a.send(Alive{5, 6}));
  Result<std::optional<Message>> r = std::optional<Message>{};
  for (int i = 0; i < 1000 && r && !*r; ++i) r = b.receive(10);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kParse);
  auto m = receive_one(b);
  ASSERT_TRUE(std::holds_alternative<Alive>(m));
  EXPECT_EQ(std::get<Alive>(m).rss_kb, 6u);
}

TEST_P(ChannelKinds, PeerCloseIsAnIoError) {
  auto pair = Channel::make_pair(GetParam());
  ASSERT_TRUE(pair);
  pair->first.close();
  auto r = pair->second.receive(100);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kIo);
}

TEST_P(ChannelKinds, StalledPeerMakesSendUnavailableNotBlocking) {
  auto pair = Channel::make_pair(GetParam());
  ASSERT_TRUE(pair);
  Status s = ok();
  int sent = 0;
  for (; sent < 100000 && s; ++sent) s = pair->first.send(Log{"info", std::string(4000, 'q')});
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kUnavailable) << s.error().message;
  EXPECT_GT(sent, 1);
}

INSTANTIATE_TEST_SUITE_P(Kinds, ChannelKinds,
                         ::testing::Values(SocketKind::kSeqPacket, SocketKind::kStream));

TEST(Channel, StreamOversizeLengthPrefixIsRefused) {
  auto pair = Channel::make_pair(SocketKind::kStream);
  ASSERT_TRUE(pair);
  const uint8_t prefix[4] = {0x00, 0x40, 0x00, 0x01};  // 4 MiB + 1
  ASSERT_EQ(::write(pair->first.fd(), prefix, 4), 4);
  auto r = pair->second.receive(100);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::kOutOfRange);
  EXPECT_FALSE(pair->second.is_open());
}

TEST(Channel, SeqPacketLengthMismatchIsRefused) {
  auto pair = Channel::make_pair(SocketKind::kSeqPacket);
  ASSERT_TRUE(pair);
  const uint8_t dgram[6] = {0x00, 0x00, 0x00, 0x09, 0x80, 0x80};
  ASSERT_EQ(::write(pair->first.fd(), dgram, 6), 6);
  auto r = pair->second.receive(100);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("disagrees"), std::string::npos);
}

TEST(Channel, ListenerAcceptsSeqPacketAndStreamFallback) {
  for (bool force_stream : {false, true}) {
    const auto path = temp_socket(force_stream ? "stream" : "seq");
    auto l = Listener::bind(path, force_stream);
    ASSERT_TRUE(l) << l.error().message;
    EXPECT_EQ(l->kind(), force_stream ? SocketKind::kStream : SocketKind::kSeqPacket);
    auto client = Channel::connect(path);
    ASSERT_TRUE(client) << client.error().message;
    EXPECT_EQ(client->kind(), l->kind());  // the client fell back when the server is a stream
    std::optional<Channel> server;
    for (int i = 0; i < 1000 && !server; ++i) {
      auto a = l->accept(10);
      ASSERT_TRUE(a);
      if (*a) server = std::move(**a);
    }
    ASSERT_TRUE(server);
    ASSERT_TRUE(client->send(Hello{1, "e"}));
    auto m = receive_one(*server);
    ASSERT_TRUE(std::holds_alternative<Hello>(m));
    EXPECT_EQ(std::get<Hello>(m).engine, "e");
  }
}

TEST(Channel, ConnectToMissingPathFailsNamingIt) {
  auto r = Channel::connect("/nonexistent/vn.sock");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("/nonexistent/vn.sock"), std::string::npos);
}

}  // namespace
}  // namespace vn::shim
