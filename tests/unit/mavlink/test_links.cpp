// Links exercised through real OS objects on loopback: a pseudo-terminal (openpty) stands in for
// the flight controller's UART, sockets on 127.0.0.1 / a temp unix path for the network kinds.

#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <pty.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <thread>
#include <vector>

#include "mavlink/link.hpp"

namespace vn::mavlink {
namespace {

// Collects what a link receives, thread-safely.
struct Sink {
  std::mutex m;
  std::condition_variable cv;
  std::vector<uint8_t> bytes;
  std::vector<std::vector<uint8_t>> chunks;
  Link::ReceiveHandler handler() {
    return [this](std::span<const uint8_t> b) {
      std::lock_guard<std::mutex> lock(m);
      bytes.insert(bytes.end(), b.begin(), b.end());
      chunks.emplace_back(b.begin(), b.end());
      cv.notify_all();
    };
  }
  // Hang guard only (a broken link would otherwise block ctest forever); not a timing assertion.
  bool wait_bytes(size_t n) {
    std::unique_lock<std::mutex> lock(m);
    return cv.wait_for(lock, std::chrono::seconds(20), [&] { return bytes.size() >= n; });
  }
};

template <class Pred>
bool eventually(Pred pred) {
  for (int i = 0; i < 2000; ++i) {  // hang guard: 20 s
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

// Reads exactly n bytes from a blocking-with-poll fd (hang guard 20 s).
std::vector<uint8_t> read_n(int fd, size_t n) {
  std::vector<uint8_t> out;
  for (int i = 0; i < 2000 && out.size() < n; ++i) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 10) <= 0) continue;
    uint8_t buf[512];
    const ssize_t k = ::read(fd, buf, std::min(sizeof(buf), n - out.size()));
    if (k > 0) out.insert(out.end(), buf, buf + k);
  }
  return out;
}

const std::vector<uint8_t> kPayload = {0xFD, 0x0A, 0x0D, 0x03, 0x11, 0x13, 0x00, 0x7F, 0xFF, 0x1C};

TEST(SerialLink, RawBytesBothWaysThroughAPseudoTerminal) {
  int master = -1, slave = -1;
  char name[256] = {};
  ASSERT_EQ(openpty(&master, &slave, name, nullptr, nullptr), 0);
  auto url = parse_link_url(fmt::format("serial:{}:921600", name));
  ASSERT_TRUE(url) << url.error().describe();
  auto link = make_link(*url);
  ASSERT_TRUE(link);
  Sink sink;
  (*link)->set_receive_handler(sink.handler());
  (*link)->start();
  ASSERT_TRUE(eventually([&] { return (*link)->stats().connected; }));
  // Put the master side in raw mode too so the test sees bytes unaltered.
  termios tio{};
  tcgetattr(master, &tio);
  cfmakeraw(&tio);
  tcsetattr(master, TCSANOW, &tio);

  // Control characters (CR, LF, ^C, XON/XOFF, ^\) must pass unchanged: termios raw.
  ASSERT_EQ(::write(master, kPayload.data(), kPayload.size()),
            static_cast<ssize_t>(kPayload.size()));
  ASSERT_TRUE(sink.wait_bytes(kPayload.size()));
  {
    std::lock_guard<std::mutex> lock(sink.m);
    EXPECT_EQ(sink.bytes, kPayload);
  }
  EXPECT_TRUE((*link)->send(kPayload));
  EXPECT_EQ(read_n(master, kPayload.size()), kPayload);

  // The slave's termios is what the link set.
  termios got{};
  ASSERT_EQ(tcgetattr(slave, &got), 0);
  EXPECT_EQ(cfgetospeed(&got), static_cast<speed_t>(B921600));
  EXPECT_EQ(got.c_lflag & (ICANON | ECHO | ISIG), 0u);
  EXPECT_EQ(got.c_iflag & (ICRNL | IXON), 0u);
  EXPECT_EQ(got.c_oflag & OPOST, 0u);
  (*link)->stop();
  ::close(slave);
  ::close(master);
}

TEST(SerialLink, HangUpDropsTheLinkAndItIsRetried) {
  int master = -1, slave = -1;
  char name[256] = {};
  ASSERT_EQ(openpty(&master, &slave, name, nullptr, nullptr), 0);
  auto link =
      make_link(*parse_link_url(fmt::format("serial:{}:115200", name)),
                LinkOptions{.reconnect_min_ns = 5 * kNsPerMs, .reconnect_max_ns = 20 * kNsPerMs});
  ASSERT_TRUE(link);
  (*link)->start();
  ASSERT_TRUE(eventually([&] { return (*link)->stats().connected; }));
  ::close(master);  // the USB adapter is unplugged
  ASSERT_TRUE(eventually([&] { return (*link)->stats().link_drops >= 1; }));
  // Reopening keeps being attempted (the slave of a closed master cannot be used again).
  const auto opens = (*link)->stats().opens + (*link)->stats().open_failures;
  ASSERT_TRUE(eventually([&] {
    const auto st = (*link)->stats();
    return st.opens + st.open_failures >= opens + 2;
  }));
  (*link)->stop();
  ::close(slave);
}

TEST(SerialLink, MissingDeviceIsRetriedWithBackoffNotFatal) {
  auto link =
      make_link(*parse_link_url("serial:/nonexistent/ttyX:115200"),
                LinkOptions{.reconnect_min_ns = 5 * kNsPerMs, .reconnect_max_ns = 20 * kNsPerMs});
  ASSERT_TRUE(link);
  (*link)->start();
  ASSERT_TRUE(eventually([&] { return (*link)->stats().open_failures >= 3; }));
  const auto st = (*link)->stats();
  EXPECT_FALSE(st.connected);
  EXPECT_NE(st.last_error.find("/nonexistent/ttyX"), std::string::npos) << st.last_error;
  (*link)->stop();
}

int bound_socket(int type, sockaddr_in& addr) {
  const int fd = ::socket(AF_INET, type, 0);
  addr = {};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  return fd;
}

TEST(UdpLink, SendsToPeerAndReceivesItsReplies) {
  sockaddr_in peer{};
  const int fd = bound_socket(SOCK_DGRAM, peer);
  auto link = make_link(*parse_link_url(fmt::format("udp://127.0.0.1:{}", ntohs(peer.sin_port))));
  ASSERT_TRUE(link);
  Sink sink;
  (*link)->set_receive_handler(sink.handler());
  (*link)->start();
  (*link)->send(kPayload);
  uint8_t buf[64];
  sockaddr_in from{};
  socklen_t flen = sizeof(from);
  pollfd p{fd, POLLIN, 0};
  ASSERT_GT(::poll(&p, 1, 20000), 0);
  const ssize_t n = ::recvfrom(fd, buf, sizeof(buf), 0, reinterpret_cast<sockaddr*>(&from), &flen);
  ASSERT_EQ(n, static_cast<ssize_t>(kPayload.size()));
  EXPECT_EQ(std::vector<uint8_t>(buf, buf + n), kPayload);
  const std::vector<uint8_t> reply = {1, 2, 3};
  ::sendto(fd, reply.data(), reply.size(), 0, reinterpret_cast<sockaddr*>(&from), flen);
  ASSERT_TRUE(sink.wait_bytes(3));
  {
    std::lock_guard<std::mutex> lock(sink.m);
    EXPECT_EQ(sink.bytes, reply);
  }
  (*link)->stop();
  ::close(fd);
}

TEST(UdpInLink, ListensAndAnswersTheLastSender) {
  // Pick a free port by binding port 0, then hand it to the link.
  sockaddr_in tmp{};
  const int probe = bound_socket(SOCK_DGRAM, tmp);
  const uint16_t port = ntohs(tmp.sin_port);
  ::close(probe);
  auto link = make_link(*parse_link_url(fmt::format("udpin://127.0.0.1:{}", port)));
  ASSERT_TRUE(link);
  Sink sink;
  (*link)->set_receive_handler(sink.handler());
  (*link)->start();
  ASSERT_TRUE(eventually([&] { return (*link)->stats().connected; }));
  (*link)->send(kPayload);  // nobody heard yet: dropped and counted
  ASSERT_TRUE(eventually([&] { return (*link)->stats().no_peer_dropped == 1; }));

  sockaddr_in a{}, b{};
  const int fa = bound_socket(SOCK_DGRAM, a);
  const int fb = bound_socket(SOCK_DGRAM, b);
  sockaddr_in dst{};
  dst.sin_family = AF_INET;
  dst.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  dst.sin_port = htons(port);
  const uint8_t one = 0x11, two = 0x22;
  ::sendto(fa, &one, 1, 0, reinterpret_cast<sockaddr*>(&dst), sizeof(dst));
  ASSERT_TRUE(sink.wait_bytes(1));
  ::sendto(fb, &two, 1, 0, reinterpret_cast<sockaddr*>(&dst), sizeof(dst));
  ASSERT_TRUE(sink.wait_bytes(2));
  (*link)->send(kPayload);
  EXPECT_EQ(read_n(fb, kPayload.size()), kPayload);  // the last sender gets the answer
  pollfd p{fa, POLLIN, 0};
  EXPECT_EQ(::poll(&p, 1, 0), 0);  // the earlier one does not
  (*link)->stop();
  ::close(fa);
  ::close(fb);
}

TEST(TcpLink, ReconnectsAfterThePeerDrops) {
  sockaddr_in addr{};
  const int lfd = bound_socket(SOCK_STREAM, addr);
  ASSERT_EQ(::listen(lfd, 4), 0);
  auto link = make_link(*parse_link_url(fmt::format("tcp://127.0.0.1:{}", ntohs(addr.sin_port))),
                        LinkOptions{.reconnect_min_ns = 5 * kNsPerMs});
  ASSERT_TRUE(link);
  Sink sink;
  (*link)->set_receive_handler(sink.handler());
  (*link)->start();
  int c1 = ::accept(lfd, nullptr, nullptr);
  ASSERT_GE(c1, 0);
  (*link)->send(kPayload);
  EXPECT_EQ(read_n(c1, kPayload.size()), kPayload);
  ::write(c1, "ab", 2);
  ASSERT_TRUE(sink.wait_bytes(2));
  ::close(c1);  // the FC side drops

  int c2 = ::accept(lfd, nullptr, nullptr);  // the link comes back by itself
  ASSERT_GE(c2, 0);
  ASSERT_TRUE(eventually([&] { return (*link)->stats().opens >= 2; }));
  (*link)->send(kPayload);
  EXPECT_EQ(read_n(c2, kPayload.size()), kPayload);
  const auto st = (*link)->stats();
  EXPECT_GE(st.link_drops, 1u);
  EXPECT_NE(st.last_error.find("peer closed"), std::string::npos) << st.last_error;
  (*link)->stop();
  ::close(c2);
  ::close(lfd);
}

TEST(UnixLink, CarriesLengthPrefixedFramesAndRejectsGarbagePrefixes) {
  const auto path =
      std::filesystem::temp_directory_path() / fmt::format("vn_mavlink_test_{}.sock", ::getpid());
  std::filesystem::remove(path);
  const int lfd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un sa{};
  sa.sun_family = AF_UNIX;
  std::snprintf(sa.sun_path, sizeof(sa.sun_path), "%s", path.c_str());
  ASSERT_EQ(::bind(lfd, reinterpret_cast<sockaddr*>(&sa), sizeof(sa)), 0);
  ASSERT_EQ(::listen(lfd, 4), 0);
  auto link = make_link(*parse_link_url("unix:" + path.string()),
                        LinkOptions{.reconnect_min_ns = 5 * kNsPerMs});
  ASSERT_TRUE(link);
  Sink sink;
  (*link)->set_receive_handler(sink.handler());
  (*link)->start();
  int c = ::accept(lfd, nullptr, nullptr);
  ASSERT_GE(c, 0);
  (*link)->send(kPayload);
  auto got = read_n(c, 4 + kPayload.size());
  ASSERT_EQ(got.size(), 4 + kPayload.size());
  EXPECT_EQ(got[0], kPayload.size());  // little-endian length
  EXPECT_EQ(got[1] | got[2] | got[3], 0);
  EXPECT_EQ(std::vector<uint8_t>(got.begin() + 4, got.end()), kPayload);

  // Two frames split across writes arrive as two whole frames.
  const std::vector<uint8_t> stream = {3, 0, 0, 0, 'a', 'b', 'c', 2, 0, 0, 0, 'x', 'y'};
  ::write(c, stream.data(), 5);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ::write(c, stream.data() + 5, stream.size() - 5);
  ASSERT_TRUE(sink.wait_bytes(5));
  {
    std::lock_guard<std::mutex> lock(sink.m);
    ASSERT_EQ(sink.chunks.size(), 2u);
    EXPECT_EQ(sink.chunks[0], (std::vector<uint8_t>{'a', 'b', 'c'}));
    EXPECT_EQ(sink.chunks[1], (std::vector<uint8_t>{'x', 'y'}));
  }
  // A prefix larger than any frame: protocol error, the link reconnects.
  const std::vector<uint8_t> bad = {0xFF, 0xFF, 0xFF, 0x7F};
  ::write(c, bad.data(), bad.size());
  int c2 = ::accept(lfd, nullptr, nullptr);
  ASSERT_GE(c2, 0);
  ASSERT_TRUE(eventually([&] { return (*link)->stats().opens >= 2; }));
  EXPECT_NE((*link)->stats().last_error.find("length prefix"), std::string::npos);
  (*link)->stop();
  ::close(c);
  ::close(c2);
  ::close(lfd);
  std::filesystem::remove(path);
}

TEST(LinkQueue, SendNeverBlocksAndDropsOldestWhenFull) {
  // Nobody listens on this unix path: the link keeps failing to open while frames pile up.
  LinkOptions o;
  o.send_queue_frames = 16;
  auto link = make_link(*parse_link_url("unix:/nonexistent/vn.sock"), o);
  ASSERT_TRUE(link);
  (*link)->start();
  int accepted = 0;
  for (int i = 0; i < 1000; ++i) accepted += (*link)->send(kPayload) ? 1 : 0;
  EXPECT_EQ(accepted, 16);
  EXPECT_EQ((*link)->stats().queue_dropped, 984u);
  (*link)->stop();
}

TEST(LinkQueue, StaleFramesAreNeverSentLate) {
  sockaddr_in peer{};
  const int fd = bound_socket(SOCK_DGRAM, peer);
  FakeClock clock(1'000 * kNsPerMs);
  LinkOptions o;
  o.max_queue_age_ns = 100 * kNsPerMs;
  // The link is not started: frames wait in the queue as if the link were down.
  auto link =
      make_link(*parse_link_url(fmt::format("udp://127.0.0.1:{}", ntohs(peer.sin_port))), o, clock);
  ASSERT_TRUE(link);
  const std::vector<uint8_t> old_frame = {0xAA}, fresh = {0xBB};
  (*link)->send(old_frame);
  clock.advance_ns(150 * kNsPerMs);
  (*link)->send(fresh);
  (*link)->start();
  EXPECT_EQ(read_n(fd, 1), fresh);
  ASSERT_TRUE(eventually([&] { return (*link)->stats().stale_dropped == 1; }));
  ASSERT_TRUE(eventually([&] { return (*link)->stats().frames_sent == 1; }));
  (*link)->stop();
  ::close(fd);
}

}  // namespace
}  // namespace vn::mavlink
