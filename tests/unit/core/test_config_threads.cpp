// ConfigStore is read by the pipeline while SIGHUP/API reloads replace it: readers must always
// see a whole, valid config (run under TSan as a THREADED test).
#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "core/config.hpp"

namespace vn {
namespace {

TEST(ConfigStoreThreads, ReadersSeeWholeConfigsWhileWritersReplace) {
  ConfigStore store;
  std::atomic<bool> stop{false};
  std::atomic<int64_t> reads{0};
  std::atomic<int64_t> torn{0};

  std::vector<std::thread> readers;
  for (int i = 0; i < 3; ++i) {
    readers.emplace_back([&] {
      while (!stop.load()) {
        const auto c = store.current();
        // Writers keep quality_min == 2 * output rate; a torn read would break the pair.
        if (c->flow_quality_min != 50 && c->flow_quality_min != static_cast<int>(2 * c->output_rate_hz)) {
          torn.fetch_add(1);
        }
        reads.fetch_add(1);
      }
    });
  }
  int accepted = 0;
  int refused = 0;
  for (int i = 1; i <= 2000; ++i) {
    Config c;
    c.output_rate_hz = static_cast<double>(1 + i % 100);
    c.flow_quality_min = static_cast<int>(2 * c.output_rate_hz);
    if (i % 10 == 0) c.camera.fps = 1000;  // invalid: must be refused, old config kept
    if (store.replace(c)) {
      ++accepted;
    } else {
      ++refused;
    }
  }
  stop.store(true);
  for (auto& t : readers) t.join();
  EXPECT_EQ(accepted, 1800);
  EXPECT_EQ(refused, 200);
  EXPECT_EQ(torn.load(), 0);
  EXPECT_GT(reads.load(), 0);
  EXPECT_DOUBLE_EQ(store.current()->camera.fps, 30.0);
}

}  // namespace
}  // namespace vn
