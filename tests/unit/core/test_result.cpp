#include <gtest/gtest.h>

#include "core/result.hpp"

namespace vn {
namespace {

Result<int> parse_positive(int v) {
  if (v <= 0) return fail(ErrorCode::kOutOfRange, "value: must be > 0, got {}", v);
  return v;
}

TEST(Result, CarriesValueOrNamedError) {
  auto good = parse_positive(3);
  ASSERT_TRUE(good.has_value());
  EXPECT_EQ(*good, 3);

  auto bad = parse_positive(-2);
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().code, ErrorCode::kOutOfRange);
  EXPECT_EQ(bad.error().message, "value: must be > 0, got -2");
  EXPECT_EQ(bad.error().describe(), "out_of_range: value: must be > 0, got -2");
}

TEST(Result, StatusOkAndFail) {
  Status s = ok();
  EXPECT_TRUE(s.has_value());
  Status f = fail(ErrorCode::kIo, "open {}: {}", "/dev/video0", "No such file");
  ASSERT_FALSE(f.has_value());
  EXPECT_EQ(f.error().describe(), "io: open /dev/video0: No such file");
}

}  // namespace
}  // namespace vn
