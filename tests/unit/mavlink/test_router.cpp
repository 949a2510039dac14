#include <gtest/gtest.h>

#include <set>
#include <variant>

#include "mavlink/clock_align.hpp"
#include "mavlink/router.hpp"

namespace vn::mavlink {
namespace {

constexpr int64_t kMs = kNsPerMs;

// A simulated FC clock: fc = local + offset; symmetric one-way delay.
struct RoundTrip {
  int64_t offset_ns;
  int64_t one_way_ns;
  SyncSample run(ClockAlign& ca, int64_t t_ns, int64_t extra_return_ns = 0) const {
    const Timesync req = ca.make_request(t_ns);
    Timesync reply;
    reply.tc1_ns = t_ns + one_way_ns + offset_ns;
    reply.ts1_ns = req.ts1_ns;
    return ca.on_reply(reply, t_ns + 2 * one_way_ns + extra_return_ns);
  }
};

TEST(ClockAlign, HalfRoundTripOffsetConvergesExactly) {
  ClockAlign ca;
  const RoundTrip link{5 * kNsPerSec, 2 * kMs};
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(link.run(ca, 100 * kNsPerSec + i * kNsPerSec), SyncSample::kAccepted);
    EXPECT_FALSE(ca.valid());
  }
  EXPECT_EQ(link.run(ca, 104 * kNsPerSec), SyncSample::kAccepted);
  ASSERT_TRUE(ca.valid());
  EXPECT_EQ(ca.offset_ns(), 5 * kNsPerSec);
  EXPECT_EQ(ca.rtt_ns(), 4 * kMs);
  EXPECT_EQ(*ca.fc_to_local_ns(200 * kNsPerSec), 195 * kNsPerSec);
  EXPECT_TRUE(ca.time_map().valid);
  EXPECT_EQ(ca.time_map().fc_us(1 * kNsPerSec), static_cast<uint64_t>(6'000'000));
}

TEST(ClockAlign, RejectsLargeRoundTripOutliers) {
  ClockAlign ca;
  const RoundTrip link{-3 * kNsPerSec, 2 * kMs};
  for (int i = 0; i < 6; ++i) link.run(ca, (10 + i) * kNsPerSec);
  ASSERT_TRUE(ca.valid());
  // The reply was delayed on the way back: a naive half-RTT would be 8 ms off.
  EXPECT_EQ(link.run(ca, 20 * kNsPerSec, 17 * kMs),
            SyncSample::kRejectedRtt);  // 21 ms > max_rtt 20 ms
  EXPECT_EQ(link.run(ca, 21 * kNsPerSec, 10 * kMs), SyncSample::kRejectedRtt);  // 14 ms > 3 × 4 ms
  EXPECT_EQ(ca.offset_ns(), -3 * kNsPerSec);
  EXPECT_EQ(ca.stats().rejected_rtt, 2u);
  // Small jitter is accepted and barely moves the estimate.
  EXPECT_EQ(link.run(ca, 22 * kNsPerSec, 1 * kMs), SyncSample::kAccepted);
  EXPECT_NEAR(static_cast<double>(ca.offset_ns() + 3 * kNsPerSec), -0.05 * kMs, 1.0);
}

TEST(ClockAlign, SingleFarSampleIsIgnoredButAConfirmedJumpResets) {
  ClockAlign ca;
  RoundTrip link{7 * kNsPerSec, 1 * kMs};
  for (int i = 0; i < 6; ++i) link.run(ca, (10 + i) * kNsPerSec);
  ASSERT_EQ(ca.offset_ns(), 7 * kNsPerSec);
  // One bogus reply 200 ms off, then normal again: no reset.
  RoundTrip bogus{7 * kNsPerSec + 200 * kMs, 1 * kMs};
  EXPECT_EQ(bogus.run(ca, 20 * kNsPerSec), SyncSample::kJumpPending);
  EXPECT_EQ(link.run(ca, 21 * kNsPerSec), SyncSample::kAccepted);
  EXPECT_EQ(ca.offset_ns(), 7 * kNsPerSec);
  // The FC rebooted: its clock is now 100 s behind. Three agreeing samples confirm it.
  RoundTrip rebooted{7 * kNsPerSec - 100 * kNsPerSec, 1 * kMs};
  EXPECT_EQ(rebooted.run(ca, 30 * kNsPerSec), SyncSample::kJumpPending);
  EXPECT_EQ(rebooted.run(ca, 31 * kNsPerSec), SyncSample::kJumpPending);
  EXPECT_EQ(ca.offset_ns(), 7 * kNsPerSec);  // not yet
  // …and the old offset is not handed out meanwhile: it may be 100 s wrong.
  EXPECT_TRUE(ca.jump_pending());
  EXPECT_FALSE(ca.time_map().valid);
  EXPECT_FALSE(ca.fc_to_local_ns(40 * kNsPerSec).has_value());
  EXPECT_EQ(rebooted.run(ca, 32 * kNsPerSec), SyncSample::kJumpReset);
  EXPECT_EQ(ca.offset_ns(), -93 * kNsPerSec);
  EXPECT_TRUE(ca.valid());
  EXPECT_TRUE(ca.time_map().valid);
  EXPECT_FALSE(ca.jump_pending());
  EXPECT_EQ(ca.stats().jumps, 1u);
}

TEST(ClockAlign, IgnoresRepliesToRequestsWeNeverMadeAndAnswersRequests) {
  ClockAlign ca;
  Timesync stray;
  stray.tc1_ns = 123;
  stray.ts1_ns = 5;
  EXPECT_EQ(ca.on_reply(stray, 10 * kNsPerSec), SyncSample::kNotOurs);
  (void)ca.make_request(10 * kNsPerSec);
  stray.ts1_ns = 11 * kNsPerSec;  // later than any request of ours
  EXPECT_EQ(ca.on_reply(stray, 12 * kNsPerSec), SyncSample::kNotOurs);
  Timesync req;
  req.tc1_ns = 0;
  req.ts1_ns = 777;
  auto ans = ClockAlign::answer(req, 42 * kNsPerSec);
  ASSERT_TRUE(ans);
  EXPECT_EQ(ans->tc1_ns, 42 * kNsPerSec);
  EXPECT_EQ(ans->ts1_ns, 777);
  EXPECT_FALSE(ClockAlign::answer(stray, 1));
}

TEST(ComponentState, FollowsEstimatorHealth) {
  const int64_t two_s = 2 * kNsPerSec;
  EXPECT_EQ(component_state(std::nullopt, -1, -1, 0, two_s, false), MAV_STATE_STANDBY);
  EXPECT_EQ(component_state(EstimatorState::kConverging, -1, 0, 0, two_s, false),
            MAV_STATE_STANDBY);
  EXPECT_EQ(component_state(EstimatorState::kConverged, -1, 0, 1, two_s, false), MAV_STATE_ACTIVE);
  EXPECT_EQ(component_state(EstimatorState::kDegraded, 0, 0, two_s - 1, two_s, false),
            MAV_STATE_ACTIVE);
  EXPECT_EQ(component_state(EstimatorState::kDegraded, 0, two_s, two_s, two_s, false),
            MAV_STATE_CRITICAL);
  EXPECT_EQ(component_state(EstimatorState::kFailed, 0, two_s, two_s, two_s, false),
            MAV_STATE_CRITICAL);
  // Converged but silent for 2 s.
  EXPECT_EQ(component_state(EstimatorState::kConverged, -1, 0, two_s, two_s, false),
            MAV_STATE_CRITICAL);
  EXPECT_EQ(component_state(EstimatorState::kConverged, -1, 0, 1, two_s, true),
            MAV_STATE_FLIGHT_TERMINATION);
}

// Captures everything the router sends, decoded.
struct Capture {
  Parser parser;
  std::vector<std::pair<Frame, Message>> got;
  std::vector<std::vector<uint8_t>> raw;
  Router::Sink sink() {
    return [this](std::span<const uint8_t> b) {
      raw.emplace_back(b.begin(), b.end());
      parser.feed(b, [&](const Frame& f) {
        auto m = decode(f);
        if (m) got.emplace_back(f, *m);
      });
      return true;
    };
  }
  template <class M>
  std::vector<std::pair<Frame, M>> all() const {
    std::vector<std::pair<Frame, M>> out;
    for (const auto& [f, m] : got) {
      if (const M* p = std::get_if<M>(&m)) out.emplace_back(f, *p);
    }
    return out;
  }
};

EstimatorOutput flow_at(int64_t t_ns, EstimatorState s) {
  EstimatorOutput out;
  out.t_ns = t_ns;
  out.output_mode = OutputMode::kOpticalFlow;
  out.state = s;
  FlowOutput f;
  f.integration_time_us = 50'000;
  f.flow_quality = 200;
  f.flow_rate_x = 0.1;
  f.flow_scale_source = ScaleSourceKind::kBaro;
  out.flow = f;
  return out;
}

TEST(Router, HeartbeatsAt1HzWithStatusFromHealthAndTermination) {
  Capture cap;
  Router router({}, cap.sink());
  int64_t t = 1 * kNsPerSec;
  router.tick(t);              // standby: no output yet
  router.tick(t + 500 * kMs);  // not due
  router.publish(flow_at(t + 900 * kMs, EstimatorState::kConverged), nullptr, t + 900 * kMs);
  router.tick(t + 1000 * kMs);    // active
  for (int i = 0; i < 30; ++i) {  // degraded for 3 s, outputs every 100 ms
    const int64_t ti = t + 1100 * kMs + static_cast<int64_t>(i) * 100 * kMs;
    router.publish(flow_at(ti, EstimatorState::kDegraded), nullptr, ti);
    router.tick(ti);
  }
  router.shutdown(t + 4200 * kMs);
  const auto hbs = cap.all<Heartbeat>();
  ASSERT_EQ(hbs.size(), 6u);  // t, t+1, t+2.1, t+3.1, t+4.0 (tick at 4.0 s), shutdown
  for (const auto& [f, hb] : hbs) {
    EXPECT_EQ(f.compid, 198);
    EXPECT_EQ(f.sysid, 1);
    EXPECT_EQ(hb.type, MAV_TYPE_ONBOARD_CONTROLLER);
    EXPECT_EQ(hb.autopilot, MAV_AUTOPILOT_INVALID);
  }
  EXPECT_EQ(hbs[0].second.system_status, MAV_STATE_STANDBY);
  EXPECT_EQ(hbs[1].second.system_status, MAV_STATE_ACTIVE);
  EXPECT_EQ(hbs[2].second.system_status, MAV_STATE_ACTIVE);    // degraded for 1 s
  EXPECT_EQ(hbs[3].second.system_status, MAV_STATE_ACTIVE);    // degraded for 2.0 s - 0.1
  EXPECT_EQ(hbs[4].second.system_status, MAV_STATE_CRITICAL);  // degraded ≥ 2 s
  EXPECT_EQ(hbs[5].second.system_status, MAV_STATE_FLIGHT_TERMINATION);
  // Sequence numbers per component increase by one per frame.
  std::vector<uint8_t> seqs;
  for (const auto& [f, m] : cap.got) seqs.push_back(f.seq);
  for (size_t i = 1; i < seqs.size(); ++i)
    EXPECT_EQ(seqs[i], static_cast<uint8_t>(seqs[i - 1] + 1));
}

TEST(Router, OnChangeHeartbeatTellsTheFcOfAFaultWithinATick) {
  Capture cap;
  RouterOptions o;
  o.critical_after_ns = 500 * kMs;
  o.heartbeat_on_change = true;
  Router router(o, cap.sink());
  const int64_t t = 1 * kNsPerSec;
  router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t);
  router.tick(t);  // scheduled: ACTIVE
  // Outputs stop at t: silent for 0.5 s → CRITICAL, sent on the 50 ms tick that sees it, not at
  // the next 1 Hz slot (t + 1 s).
  for (int64_t ti = t + 50 * kMs; ti <= t + 900 * kMs; ti += 50 * kMs) router.tick(ti);
  auto hbs = cap.all<Heartbeat>();
  ASSERT_EQ(hbs.size(), 2u);
  EXPECT_EQ(hbs[0].second.system_status, MAV_STATE_ACTIVE);
  EXPECT_EQ(hbs[1].second.system_status, MAV_STATE_CRITICAL);
  // Back to good output: ACTIVE goes out at once too (after the 200 ms spacing).
  router.publish(flow_at(t + 950 * kMs, EstimatorState::kConverged), nullptr, t + 950 * kMs);
  router.tick(t + 950 * kMs);
  hbs = cap.all<Heartbeat>();
  ASSERT_EQ(hbs.size(), 3u);
  EXPECT_EQ(hbs[2].second.system_status, MAV_STATE_ACTIVE);
  // No change: nothing until the 1 Hz slot (1 s after the last one).
  for (int64_t ti = t + 1000 * kMs; ti < t + 1950 * kMs; ti += 50 * kMs) {
    router.publish(flow_at(ti, EstimatorState::kConverged), nullptr, ti);
    router.tick(ti);
  }
  EXPECT_EQ(cap.all<Heartbeat>().size(), 3u);
  router.tick(t + 1950 * kMs);
  EXPECT_EQ(cap.all<Heartbeat>().size(), 4u);
}

TEST(Router, InboundCountersTellHeartbeatsFromTraffic) {
  Capture cap;
  Router router({}, cap.sink());
  EXPECT_EQ(router.stats().last_inbound_ns, -1);
  Heartbeat fc;
  fc.autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA;
  router.on_bytes(encode(fc, FrameHeader{0, 1, 1}), 10 * kMs);
  Heartbeat peer;  // another companion on the FC's system: not the FC
  peer.autopilot = MAV_AUTOPILOT_INVALID;
  router.on_bytes(encode(peer, FrameHeader{0, 1, 191}), 20 * kMs);
  router.on_bytes(encode(Heartbeat{}, FrameHeader{0, 7, 1}), 25 * kMs);  // foreign system
  const auto st = router.stats();
  EXPECT_EQ(st.last_fc_heartbeat_ns, 10 * kMs);
  EXPECT_EQ(st.last_inbound_ns, 20 * kMs);
  EXPECT_EQ(st.inbound_gap_ns, 10 * kMs);
}

TEST(Router, VioGoesOutOnItsOwnComponentAndFlowOnTheFlowComponent) {
  Capture cap;
  RouterOptions o;
  o.flow_component_id = 158;  // configurable (the registry's PERIPHERAL)
  Router router(o, cap.sink());
  const int64_t t = 5 * kNsPerSec;
  EstimatorOutput vio;
  vio.t_ns = t;
  vio.output_mode = OutputMode::kVio;
  vio.state = EstimatorState::kConverged;
  vio.vio = VioOutput{};
  EXPECT_EQ(router.publish(vio, nullptr, t), Refusal::kNone);
  EXPECT_EQ(router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t), Refusal::kNone);
  router.tick(t);
  const auto odo = cap.all<Odometry>();
  ASSERT_EQ(odo.size(), 1u);
  EXPECT_EQ(odo[0].first.compid, 197);
  const auto of = cap.all<OpticalFlow>();
  ASSERT_EQ(of.size(), 1u);
  EXPECT_EQ(of[0].first.compid, 158);
  std::set<uint8_t> hb_comps;
  for (const auto& [f, hb] : cap.all<Heartbeat>()) hb_comps.insert(f.compid);
  EXPECT_EQ(hb_comps, (std::set<uint8_t>{158, 197}));
}

TEST(Router, TimesyncMapsInboundToLocalAndOutgoingStaysOnOurClock) {
  Capture cap;
  Router router({}, cap.sink());
  const int64_t fc_offset = 42 * kNsPerSec;
  std::vector<std::pair<RawImu, RxMeta>> imu;
  router.subscribe<RawImu>([&](const RawImu& m, const RxMeta& meta) { imu.emplace_back(m, meta); });
  uint8_t fc_seq = 0;
  auto fc_send = [&](const Message& m, int64_t now, uint8_t sysid = 1) {
    router.on_bytes(encode(m, FrameHeader{fc_seq++, sysid, 1}), now);
  };
  // Before sync, an IMU sample has no mapped time.
  RawImu raw;
  raw.time_usec = 50'000'000;
  raw.xacc = 1000;
  fc_send(raw, 1 * kNsPerSec);
  ASSERT_EQ(imu.size(), 1u);
  EXPECT_FALSE(imu[0].second.t_sample_ns.has_value());

  for (int i = 0; i < 6; ++i) {
    const int64_t t = (10 + i) * kNsPerSec;
    router.tick(t);
    const auto reqs = cap.all<Timesync>();
    ASSERT_EQ(reqs.size(), static_cast<size_t>(i + 1));
    const Timesync& req = reqs.back().second;
    EXPECT_EQ(req.tc1_ns, 0);
    EXPECT_EQ(req.ts1_ns, t);
    Timesync reply;
    reply.tc1_ns = t + 1 * kMs + fc_offset;
    reply.ts1_ns = req.ts1_ns;
    fc_send(reply, t + 2 * kMs);
  }
  ASSERT_TRUE(router.time_map().valid);
  EXPECT_EQ(router.time_map().offset_ns, fc_offset);

  const int64_t t = 20 * kNsPerSec;
  router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t);
  const auto of = cap.all<OpticalFlow>();
  ASSERT_EQ(of.size(), 1u);
  // ArduPilot maps time_usec with its own jitter correction: our clock, no offset applied.
  EXPECT_EQ(of[0].second.time_usec, static_cast<uint64_t>(t / kNsPerUs));

  raw.time_usec = static_cast<uint64_t>((19 * kNsPerSec + fc_offset) / kNsPerUs);
  fc_send(raw, t);
  ASSERT_EQ(imu.size(), 2u);
  ASSERT_TRUE(imu[1].second.t_sample_ns.has_value());
  EXPECT_EQ(*imu[1].second.t_sample_ns, 19 * kNsPerSec);  // FC time mapped back to local
  EXPECT_EQ(imu[1].second.t_rx_ns, t);
  EXPECT_EQ(imu[1].first.xacc, 1000);

  // The FC's own TIMESYNC request is answered with our clock.
  Timesync fc_req;
  fc_req.tc1_ns = 0;
  fc_req.ts1_ns = 999;
  fc_send(fc_req, 21 * kNsPerSec);
  const auto ts = cap.all<Timesync>();
  EXPECT_EQ(ts.back().second.tc1_ns, 21 * kNsPerSec);
  EXPECT_EQ(ts.back().second.ts1_ns, 999);
  EXPECT_EQ(router.stats().timesync_answers, 1u);
}

TEST(Router, InboundOnlyFromTheFcSystem) {
  Capture cap;
  RouterOptions o;
  o.fc_system_id = 3;
  Router router(o, cap.sink());
  int attitudes = 0, heartbeats = 0;
  router.subscribe<Attitude>([&](const Attitude& a, const RxMeta& m) {
    ++attitudes;
    EXPECT_FLOAT_EQ(a.roll_rad, 0.25f);
    EXPECT_EQ(m.sysid, 3);
  });
  router.subscribe<Heartbeat>([&](const Heartbeat&, const RxMeta&) { ++heartbeats; });
  Attitude att;
  att.roll_rad = 0.25f;
  att.time_boot_ms = 1000;
  router.on_bytes(encode(att, FrameHeader{0, 3, 1}), 1);
  router.on_bytes(encode(att, FrameHeader{0, 255, 190}), 2);  // a GCS on the same link
  router.on_bytes(encode(Heartbeat{}, FrameHeader{1, 3, 1}), 3);
  EXPECT_EQ(attitudes, 1);
  EXPECT_EQ(heartbeats, 1);
  EXPECT_EQ(router.stats().inbound_foreign, 1u);
  EXPECT_EQ(router.stats().inbound_delivered, 2u);
  const auto senders = router.sender_stats();
  EXPECT_EQ(senders.at((3 << 8) | 1).frames, 2u);
  EXPECT_EQ(senders.at((255 << 8) | 190).frames, 1u);
}

TEST(Router, InavSendsMspFramesAndNoMavlink) {
  Capture cap;
  RouterOptions o;
  o.encoder.firmware = Firmware::kInav;
  Router router(o, cap.sink());
  const int64_t t = 3 * kNsPerSec;
  router.tick(t);
  EXPECT_EQ(router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t), Refusal::kNone);
  router.tick(t + kNsPerSec);
  ASSERT_EQ(cap.raw.size(), 1u);
  EXPECT_EQ(cap.raw[0][0], '$');
  EXPECT_EQ(cap.raw[0][1], 'X');
  EXPECT_TRUE(cap.got.empty());
}

// PX4's side of TIMESYNC, as in PX4 src/lib/timesync/Timesync.cpp: from a reply to its own
// request, offset = (ts1 + now)/2 − tc1 (PX4 − remote, µs); sync_stamp(t) = t + offset.
struct Px4TimesyncModel {
  int64_t px4_minus_local_ns{0};  // PX4's hrt clock = our monotonic clock + this
  double offset_us{0};
  uint64_t sync_stamp(uint64_t remote_us) const {
    return static_cast<uint64_t>(static_cast<double>(remote_us) + offset_us);
  }
};

TEST(Router, Px4ConvertsOurStampsWithTheOffsetItMeasuresFromOurAnswers) {
  Capture cap;
  RouterOptions o;
  o.encoder.firmware = Firmware::kPx4;
  Router router(o, cap.sink());
  Px4TimesyncModel px4{.px4_minus_local_ns = 37 * kNsPerSec};
  uint8_t seq = 0;
  // PX4 asks (tc1 = 0, ts1 = its clock); we answer 1 ms later; the answer is back 1 ms after that.
  const int64_t t_local = 5 * kNsPerSec;
  Timesync req;
  req.tc1_ns = 0;
  req.ts1_ns = t_local + px4.px4_minus_local_ns;
  router.on_bytes(encode(req, FrameHeader{seq++, 1, 1}), t_local + 1 * kMs);
  const auto answers = cap.all<Timesync>();
  ASSERT_EQ(answers.size(), 1u);
  const Timesync& ans = answers[0].second;
  EXPECT_EQ(ans.tc1_ns, t_local + 1 * kMs);  // our monotonic clock
  EXPECT_EQ(ans.ts1_ns, req.ts1_ns);
  EXPECT_EQ(ans.target_system, 1);  // addressed to the asker
  EXPECT_EQ(ans.target_component, 1);
  const double px4_now_us = static_cast<double>(t_local + 2 * kMs + px4.px4_minus_local_ns) / 1e3;
  px4.offset_us = (static_cast<double>(ans.ts1_ns) / 1e3 + px4_now_us) / 2.0 -
                  static_cast<double>(ans.tc1_ns) / 1e3;

  // Our own TIMESYNC (with the FC at the same +37 s) converges too; it must not leak into the
  // stamp.
  for (int i = 0; i < 6; ++i) {
    const int64_t t = (10 + i) * kNsPerSec;
    router.tick(t);
    Timesync reply;
    reply.tc1_ns = t + 1 * kMs + px4.px4_minus_local_ns;
    reply.ts1_ns = cap.all<Timesync>().back().second.ts1_ns;
    router.on_bytes(encode(reply, FrameHeader{seq++, 1, 1}), t + 2 * kMs);
  }
  ASSERT_TRUE(router.time_map().valid);

  const int64_t t = 20 * kNsPerSec;
  router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t);
  const auto of = cap.all<OpticalFlowRad>();
  ASSERT_EQ(of.size(), 1u);
  // PX4's timestamp_sample = the measurement's time on PX4's clock (within a µs of rounding).
  const double expected_px4_us = static_cast<double>(t + px4.px4_minus_local_ns) / 1e3;
  EXPECT_NEAR(static_cast<double>(px4.sync_stamp(of[0].second.time_usec)), expected_px4_us, 1.0);
  // Had we sent FC time, PX4 would have put the sample 37 s into the future.
  const uint64_t fc_stamped = router.time_map().fc_us(t);
  EXPECT_GT(static_cast<double>(px4.sync_stamp(fc_stamped)) - expected_px4_us, 36e6);
}

TEST(Router, TimesyncRequestsForAnotherSystemAreNotAnswered) {
  Capture cap;
  Router router({}, cap.sink());  // our system id 1
  Timesync req;
  req.tc1_ns = 0;
  req.ts1_ns = 123;
  req.target_system = 42;
  router.on_bytes(encode(req, FrameHeader{0, 1, 1}), 1 * kNsPerSec);
  EXPECT_TRUE(cap.all<Timesync>().empty());
  req.target_system = 0;  // broadcast
  router.on_bytes(encode(req, FrameHeader{1, 1, 1}), 2 * kNsPerSec);
  EXPECT_EQ(cap.all<Timesync>().size(), 1u);
  EXPECT_EQ(router.stats().timesync_answers, 1u);
}

TEST(Router, FcImuTemperatureGoesIntoOpticalFlowRadUntilStale) {
  Capture cap;
  RouterOptions o;
  o.encoder.firmware = Firmware::kPx4;
  Router router(o, cap.sink());
  ScaledImu2 imu;
  imu.temperature_cdegC = 4321;
  router.on_bytes(encode(imu, FrameHeader{0, 1, 1}), 1 * kNsPerSec);
  int64_t t = 1 * kNsPerSec + 500 * kMs;
  router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t);
  t = 3 * kNsPerSec + 600 * kMs;  // 2.6 s after the last IMU temperature
  router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t);
  router.note_imu_temperature(0, t);  // a companion IMU at exactly 0.00 °C
  t += 100 * kMs;
  router.publish(flow_at(t, EstimatorState::kConverged), nullptr, t);
  const auto of = cap.all<OpticalFlowRad>();
  ASSERT_EQ(of.size(), 3u);
  EXPECT_EQ(of[0].second.temperature_cdegC, 4321);
  EXPECT_EQ(of[1].second.temperature_cdegC, 0);  // stale: unknown
  EXPECT_EQ(of[2].second.temperature_cdegC, 1);  // 0 would read as "not provided"
}

TEST(Router, OptionsFromConfig) {
  Config c;
  c.mode = Mode::kVio;
  c.firmware = Firmware::kPx4;
  c.mavlink.system_id = 2;
  c.mavlink.fc_system_id = 3;
  c.mavlink.flow_component_id = 158;
  c.mavlink.vio_component_id = 197;
  c.mavlink.rates.vio_hz = 50.0;
  const RouterOptions ro = router_options(c);
  EXPECT_EQ(ro.system_id, 2);
  EXPECT_EQ(ro.fc_system_id, 3);
  EXPECT_EQ(ro.flow_component_id, 158);
  EXPECT_EQ(ro.vio_component_id, 197);
  EXPECT_FALSE(ro.flow_component);
  EXPECT_TRUE(ro.vio_component);
  EXPECT_EQ(ro.encoder.firmware, Firmware::kPx4);
  EXPECT_EQ(ro.encoder.target_system, 3);
  EXPECT_EQ(ro.encoder.vio_min_interval_ns, 18 * kMs);
}

}  // namespace
}  // namespace vn::mavlink
