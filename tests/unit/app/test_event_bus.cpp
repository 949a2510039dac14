#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "app/event_bus.hpp"

namespace vn::app {
namespace {

TEST(EventBus, DeliversByTopicAndToWildcards) {
  EventBus bus;
  int modes = 0;
  int all = 0;
  const int a = bus.subscribe(Topic::kSetMode, [&](const Event& e) {
    EXPECT_EQ(e.payload["mode"], "vio");
    ++modes;
  });
  bus.subscribe(std::nullopt, [&](const Event&) { ++all; });
  bus.publish({Topic::kSetMode, {{"mode", "vio"}}, 1});
  bus.publish({Topic::kHealth, {{"flowQuality", 10}}, 2});
  EXPECT_EQ(modes, 1);
  EXPECT_EQ(all, 2);
  bus.unsubscribe(a);
  bus.publish({Topic::kSetMode, {{"mode", "vio"}}, 3});
  EXPECT_EQ(modes, 1);
  EXPECT_EQ(all, 3);
  EXPECT_EQ(bus.published(), 3);
}

TEST(EventBus, HandlerMayUnsubscribeItself) {
  EventBus bus;
  int calls = 0;
  int id = 0;
  id = bus.subscribe(Topic::kLog, [&](const Event&) {
    ++calls;
    bus.unsubscribe(id);
  });
  bus.publish({Topic::kLog, {}, 0});
  bus.publish({Topic::kLog, {}, 0});
  EXPECT_EQ(calls, 1);
}

TEST(EventBus, TopicNamesRoundTrip) {
  for (Topic t : {Topic::kSetMode, Topic::kUploadCalibration, Topic::kStartCalibration, Topic::kCalibrationProgress,
                  Topic::kCalibrationComplete, Topic::kRecalibrateImuBiases, Topic::kHealth, Topic::kLog}) {
    auto back = parse_topic(to_string(t));
    ASSERT_TRUE(back);
    EXPECT_EQ(*back, t);
  }
  EXPECT_FALSE(parse_topic("launch_missiles"));
}

TEST(EventBus, ConcurrentPublishAndSubscribe) {
  EventBus bus;
  std::atomic<int> seen{0};
  bus.subscribe(Topic::kHealth, [&](const Event&) { seen.fetch_add(1); });
  std::thread publisher([&] {
    for (int i = 0; i < 2000; ++i) bus.publish({Topic::kHealth, {{"i", i}}, i});
  });
  std::thread churn([&] {
    for (int i = 0; i < 200; ++i) {
      const int id = bus.subscribe(Topic::kHealth, [&](const Event&) { seen.fetch_add(1); });
      bus.unsubscribe(id);
    }
  });
  publisher.join();
  churn.join();
  EXPECT_GE(seen.load(), 2000);  // the persistent subscriber saw every event
  EXPECT_EQ(bus.published(), 2000);
}

}  // namespace
}  // namespace vn::app

namespace vn::app {
namespace {

// After unsubscribe returns the handler is not running anywhere, so its captures may die.
TEST(EventBus, UnsubscribeWaitsForARunningHandler) {
  EventBus bus;
  std::atomic<bool> entered{false};
  std::atomic<bool> release{false};
  std::atomic<bool> finished{false};
  const int id = bus.subscribe(Topic::kLog, [&](const Event&) {
    entered = true;
    while (!release) std::this_thread::yield();
    finished = true;
  });
  std::thread publisher([&] { bus.publish({Topic::kLog, {}, 0}); });
  while (!entered) std::this_thread::yield();
  std::atomic<bool> unsubscribed{false};
  std::thread remover([&] {
    bus.unsubscribe(id);
    unsubscribed = true;
  });
  // The remover must still be waiting: the handler has not finished.
  for (int i = 0; i < 1000; ++i) std::this_thread::yield();
  EXPECT_FALSE(unsubscribed.load());
  release = true;
  remover.join();
  publisher.join();
  EXPECT_TRUE(finished.load());
  EXPECT_TRUE(unsubscribed.load());
  int calls = 0;
  bus.subscribe(Topic::kLog, [&](const Event&) { ++calls; });
  bus.publish({Topic::kLog, {}, 0});
  EXPECT_EQ(calls, 1);  // the removed handler was not called again (it would hang on `release`)
}

}  // namespace
}  // namespace vn::app
