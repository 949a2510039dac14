// The JSON-lines health socket with real Unix sockets: lines arrive whole and in order at every
// client, hung-up and stalled clients are dropped without blocking the publisher, a stale socket
// file is replaced and a user's regular file never is.
#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "app/health_socket.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;

fs::path temp_socket(const std::string& name) {
  return fs::temp_directory_path() / ("vn_hs_" + std::to_string(::getpid()) + "_" + name);
}

int connect_to(const fs::path& p) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, p.c_str(), sizeof(a.sun_path) - 1);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Reads until `lines` newlines arrived or 5 s passed (a hang guard).
std::string read_lines(int fd, int lines) {
  std::string got;
  std::array<char, 4096> buf{};
  for (int i = 0; i < 250 && std::count(got.begin(), got.end(), '\n') < lines; ++i) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    const ssize_t n = ::recv(fd, buf.data(), buf.size(), 0);
    if (n <= 0) break;
    got.append(buf.data(), static_cast<size_t>(n));
  }
  return got;
}

template <class Pred>
bool eventually(Pred pred) {
  for (int i = 0; i < 250 && !pred(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  return pred();
}

TEST(HealthSocket, EveryClientGetsWholeLinesInOrder) {
  const auto path = temp_socket("order");
  HealthSocket hs({.path = path});
  ASSERT_TRUE(hs.start());
  const int a = connect_to(path);
  const int b = connect_to(path);
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  ASSERT_TRUE(eventually([&] { return hs.stats().connected == 2; }));
  hs.publish(R"({"seq":1})");
  hs.publish(R"({"seq":2})");
  hs.publish(R"({"seq":3})");
  const std::string want = "{\"seq\":1}\n{\"seq\":2}\n{\"seq\":3}\n";
  EXPECT_EQ(read_lines(a, 3), want);
  EXPECT_EQ(read_lines(b, 3), want);
  EXPECT_EQ(hs.stats().lines, 6u);
  ::close(a);
  ::close(b);
  hs.stop();
  EXPECT_FALSE(fs::exists(path));
}

TEST(HealthSocket, HungUpAndStalledClientsAreDroppedWithoutBlocking) {
  const auto path = temp_socket("drop");
  HealthSocket hs({.path = path, .max_clients = 2});
  ASSERT_TRUE(hs.start());
  const int gone = connect_to(path);
  const int stalled = connect_to(path);
  ASSERT_TRUE(eventually([&] { return hs.stats().connected == 2; }));
  const int third = connect_to(path);  // over max_clients: closed by the server
  ASSERT_TRUE(eventually([&] { return hs.stats().refused == 1; }));
  ::close(third);
  ::close(gone);
  // The stalled client never reads: a big line fills its buffer and it is dropped; the publisher
  // returns every time (this test would hang otherwise).
  const std::string big(256 * 1024, 'x');
  for (int i = 0; i < 64 && hs.stats().connected > 0; ++i) hs.publish("\"" + big + "\"");
  EXPECT_EQ(hs.stats().connected, 0u);
  EXPECT_EQ(hs.stats().dropped, 2u);
  ::close(stalled);
  hs.stop();
}

TEST(HealthSocket, ReplacesAStaleSocketButNeverARegularFile) {
  const auto path = temp_socket("stale");
  {
    HealthSocket first({.path = path});
    ASSERT_TRUE(first.start());
  }  // stop() removed it; now leave a stale socket file as a crash would
  {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof(a.sun_path) - 1);
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    ::close(fd);
  }
  ASSERT_TRUE(fs::is_socket(path));
  HealthSocket second({.path = path});
  EXPECT_TRUE(second.start());
  second.stop();

  const auto file = temp_socket("file");
  std::ofstream(file) << "operator notes\n";
  HealthSocket third({.path = file});
  const auto r = third.start();
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("not a socket"), std::string::npos) << r.error().message;
  std::ifstream in(file);
  std::string text;
  std::getline(in, text);
  EXPECT_EQ(text, "operator notes");
  fs::remove(file);
}

}  // namespace
}  // namespace vn::app
