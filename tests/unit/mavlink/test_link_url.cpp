#include <gtest/gtest.h>

#include "mavlink/link_url.hpp"

namespace vn::mavlink {
namespace {

TEST(LinkUrl, ParsesEveryScheme) {
  auto s = parse_link_url("serial:/dev/ttyAMA0:921600");
  ASSERT_TRUE(s) << s.error().describe();
  EXPECT_EQ(s->kind, LinkKind::kSerial);
  EXPECT_EQ(s->path, "/dev/ttyAMA0");
  EXPECT_EQ(s->baud, 921600u);
  EXPECT_EQ(s->to_string(), "serial:/dev/ttyAMA0:921600");

  auto u = parse_link_url("udp://127.0.0.1:14550");
  ASSERT_TRUE(u);
  EXPECT_EQ(u->kind, LinkKind::kUdp);
  EXPECT_EQ(u->host, "127.0.0.1");
  EXPECT_EQ(u->port, 14550);

  auto ui = parse_link_url("udpin://0.0.0.0:14551");
  ASSERT_TRUE(ui);
  EXPECT_EQ(ui->kind, LinkKind::kUdpIn);
  EXPECT_EQ(ui->to_string(), "udpin://0.0.0.0:14551");

  auto t = parse_link_url("tcp://localhost:5760");
  ASSERT_TRUE(t);
  EXPECT_EQ(t->kind, LinkKind::kTcp);
  EXPECT_EQ(t->host, "localhost");
  EXPECT_EQ(t->port, 5760);

  auto x = parse_link_url("unix:/run/ados/mavlink.sock");
  ASSERT_TRUE(x);
  EXPECT_EQ(x->kind, LinkKind::kUnix);
  EXPECT_EQ(x->path, "/run/ados/mavlink.sock");
}

void expect_error(std::string_view url, std::string_view mentions) {
  auto r = parse_link_url(url);
  ASSERT_FALSE(r) << url;
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find(mentions), std::string::npos)
      << url << " -> " << r.error().message;
}

TEST(LinkUrl, RejectsBadUrlsNamingTheProblem) {
  expect_error("", "unknown scheme");
  expect_error("http://x:1", "unknown scheme");
  expect_error("udp://127.0.0.1", "missing ':port'");
  expect_error("udp://:14550", "empty host");
  expect_error("udp://127.0.0.1:0", "port '0'");
  expect_error("udp://127.0.0.1:65536", "port '65536'");
  expect_error("tcp://127.0.0.1:57x0", "port '57x0'");
  expect_error("tcp://a/b:1", "contains '/'");
  expect_error("serial:/dev/ttyS0", "':BAUD'");
  expect_error("serial:/dev/ttyS0:fast", "baud 'fast'");
  expect_error("serial:/dev/ttyS0:12345", "baud 12345 is not supported");
  expect_error("serial:ttyS0:115200", "absolute path");
  expect_error("unix:relative.sock", "absolute");
  expect_error("unix:/" + std::string(120, 'a'), "longer than 107");
}

}  // namespace
}  // namespace vn::mavlink
