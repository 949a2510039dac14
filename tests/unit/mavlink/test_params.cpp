#include <gtest/gtest.h>

#include <cstring>
#include <map>
#include <set>
#include <variant>

#include "mavlink/params.hpp"

namespace vn::mavlink {
namespace {

// A flight controller's parameter store that answers like the real firmware does (synchronously).
struct FakeFc {
  Firmware fw;
  std::map<std::string, std::pair<double, uint8_t>> params;
  std::set<std::string> read_only;  // silently keeps its value on PARAM_SET
  int sets = 0;
  ParamClient* client = nullptr;

  void reply(const std::string& name) {
    const auto& [v, t] = params.at(name);
    ParamValue pv;
    std::memcpy(pv.param_id.data(), name.data(), std::min<size_t>(16, name.size()));
    pv.param_type = t;
    pv.param_value = encode_param_value(v, t, fw);
    pv.param_count = static_cast<uint16_t>(params.size());
    client->on_param_value(pv);
  }
  void handle(const Message& m) {
    if (const auto* r = std::get_if<ParamRequestRead>(&m)) {
      const std::string name = param_name(r->param_id);
      if (params.count(name)) reply(name);
    } else if (const auto* s = std::get_if<ParamSet>(&m)) {
      const std::string name = param_name(s->param_id);
      ++sets;
      if (!params.count(name)) return;
      if (!read_only.count(name)) {
        params[name].first = decode_param_value(s->param_value, s->param_type, fw);
      }
      reply(name);
    }
  }
};

struct Harness {
  FakeFc fc;
  ParamClient client;
  explicit Harness(Firmware fw)
      : fc{fw, {}, {}, 0, nullptr},
        client(ParamClientOptions{.firmware = fw, .timeout_ns = 1 * kNsPerMs},
               [this](const Message& m) { fc.handle(m); }) {
    fc.client = &client;
  }
};

TEST(ParamEncoding, Px4IsBytewiseArduPilotIsNumeric) {
  const float px4 = encode_param_value(5, MAV_PARAM_TYPE_INT32, Firmware::kPx4);
  uint32_t bits = 0;
  std::memcpy(&bits, &px4, 4);
  EXPECT_EQ(bits, 5u);
  EXPECT_EQ(decode_param_value(px4, MAV_PARAM_TYPE_INT32, Firmware::kPx4), 5.0);
  EXPECT_EQ(encode_param_value(5, MAV_PARAM_TYPE_INT8, Firmware::kArduPilot), 5.0f);
  // -3's bit pattern is a NaN as a float: it must survive the round trip bit for bit.
  const float neg = encode_param_value(-3, MAV_PARAM_TYPE_INT32, Firmware::kPx4);
  std::memcpy(&bits, &neg, 4);
  EXPECT_EQ(bits, 0xFFFFFFFDu);
  EXPECT_EQ(decode_param_value(neg, MAV_PARAM_TYPE_INT32, Firmware::kPx4), -3.0);
  EXPECT_EQ(encode_param_value(20.5, MAV_PARAM_TYPE_REAL32, Firmware::kPx4), 20.5f);
}

std::map<std::string, double> as_map(const std::vector<ParamTarget>& t) {
  std::map<std::string, double> m;
  for (const auto& p : t) {
    EXPECT_FALSE(m.count(p.name)) << "duplicate " << p.name;
    m[p.name] = p.value;
  }
  return m;
}

TEST(ParamTable, ArduPilotOpticalFlowMatchesDesign) {
  auto t = fc_param_targets({.firmware = Firmware::kArduPilot, .mode = "optical_flow"});
  ASSERT_TRUE(t);
  EXPECT_EQ(as_map(*t), (std::map<std::string, double>{{"FLOW_TYPE", 5},
                                                       {"EK3_SRC1_VELXY", 5},
                                                       {"EK3_SRC1_POSXY", 0},
                                                       {"EK3_SRC1_POSZ", 1},
                                                       {"RNGFND1_TYPE", 10},
                                                       {"RNGFND1_ORIENT", 25}}));
  auto no_rf = fc_param_targets({.firmware = Firmware::kArduPilot,
                                 .mode = "optical_flow",
                                 .companion_rangefinder = false,
                                 .flow_delay_ms = 12.4});
  ASSERT_TRUE(no_rf);
  const auto m = as_map(*no_rf);
  EXPECT_FALSE(m.count("RNGFND1_TYPE"));
  EXPECT_EQ(m.at("EK3_FLOW_DELAY"), 12);
}

TEST(ParamTable, ArduPilotVioMatchesDesign) {
  auto t = fc_param_targets(
      {.firmware = Firmware::kArduPilot, .mode = "vio_openvins", .vio_delay_ms = 35});
  ASSERT_TRUE(t);
  EXPECT_EQ(as_map(*t), (std::map<std::string, double>{{"VISO_TYPE", 3},
                                                       {"EK3_SRC1_POSXY", 6},
                                                       {"EK3_SRC1_VELXY", 6},
                                                       {"EK3_SRC1_POSZ", 1},
                                                       {"EK3_SRC1_YAW", 6},
                                                       {"VISO_DELAY_MS", 35}}));
  // Hybrid: the union, each parameter once, vision winning the shared sources.
  auto h = fc_param_targets({.firmware = Firmware::kArduPilot, .mode = "hybrid_of_plus_vio"});
  ASSERT_TRUE(h);
  const auto m = as_map(*h);
  EXPECT_EQ(m.at("FLOW_TYPE"), 5);
  EXPECT_EQ(m.at("VISO_TYPE"), 3);
  EXPECT_EQ(m.at("EK3_SRC1_VELXY"), 6);
}

TEST(ParamTable, Px4AndInav) {
  auto f = fc_param_targets(
      {.firmware = Firmware::kPx4, .mode = "optical_flow", .px4_flow_rotation = 2});
  ASSERT_TRUE(f);
  EXPECT_EQ(
      as_map(*f),
      (std::map<std::string, double>{
          {"EKF2_OF_CTRL", 1}, {"SENS_FLOW_ROT", 2}, {"EKF2_OF_DELAY", 20}, {"EKF2_OF_QMIN", 50}}));
  auto v = fc_param_targets({.firmware = Firmware::kPx4, .mode = "vio"});
  ASSERT_TRUE(v);
  EXPECT_EQ(as_map(*v).at("EKF2_EV_CTRL"), 15);
  auto inav_vio = fc_param_targets({.firmware = Firmware::kInav, .mode = "vio"});
  ASSERT_FALSE(inav_vio);
  EXPECT_NE(inav_vio.error().message.find("VIO"), std::string::npos);
  auto inav_flow = fc_param_targets({.firmware = Firmware::kInav, .mode = "optical_flow"});
  ASSERT_FALSE(inav_flow);
  EXPECT_NE(inav_flow.error().message.find("opflow_hardware"), std::string::npos);
  auto bad = fc_param_targets({.firmware = Firmware::kPx4, .mode = "warp_drive"});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("warp_drive"), std::string::npos);
}

TEST(FcSetup, PlansOnlyWhatDiffersAndAppliesWithReadBack) {
  Harness h(Firmware::kArduPilot);
  h.fc.params = {
      {"FLOW_TYPE", {0, MAV_PARAM_TYPE_INT8}},      {"EK3_SRC1_VELXY", {5, MAV_PARAM_TYPE_INT8}},
      {"EK3_SRC1_POSXY", {3, MAV_PARAM_TYPE_INT8}}, {"EK3_SRC1_POSZ", {1, MAV_PARAM_TYPE_INT8}},
      {"RNGFND1_TYPE", {10, MAV_PARAM_TYPE_INT8}},  {"RNGFND1_ORIENT", {25, MAV_PARAM_TYPE_INT8}}};
  auto plan = plan_fc_setup(h.client, {.firmware = Firmware::kArduPilot, .mode = "optical_flow"});
  ASSERT_TRUE(plan) << plan.error().describe();
  EXPECT_EQ(h.fc.sets, 0);  // planning never writes
  std::vector<std::string> to_change;
  for (const auto& c : plan->changes) {
    if (c.needs_change) to_change.push_back(c.target.name);
  }
  EXPECT_EQ(to_change, (std::vector<std::string>{"FLOW_TYPE", "EK3_SRC1_POSXY"}));
  EXPECT_TRUE(plan->missing.empty());

  auto applied = apply_fc_setup(h.client, *plan);
  ASSERT_TRUE(applied) << applied.error().describe();
  ASSERT_EQ(applied->size(), 2u);
  EXPECT_EQ((*applied)[0].name, "FLOW_TYPE");
  EXPECT_EQ((*applied)[0].before, 0);
  EXPECT_EQ((*applied)[0].after, 5);
  EXPECT_EQ(h.fc.params["FLOW_TYPE"].first, 5);
  EXPECT_EQ(h.fc.params["EK3_SRC1_POSXY"].first, 0);
  EXPECT_EQ(h.fc.sets, 2);
}

TEST(FcSetup, Px4IntegersTravelBytewise) {
  Harness h(Firmware::kPx4);
  h.fc.params = {{"EKF2_OF_CTRL", {0, MAV_PARAM_TYPE_INT32}},
                 {"SENS_FLOW_ROT", {0, MAV_PARAM_TYPE_INT32}},
                 {"EKF2_OF_DELAY", {20, MAV_PARAM_TYPE_REAL32}},
                 {"EKF2_OF_QMIN", {1, MAV_PARAM_TYPE_INT32}}};
  auto plan = plan_fc_setup(h.client, {.firmware = Firmware::kPx4, .mode = "optical_flow"});
  ASSERT_TRUE(plan);
  auto applied = apply_fc_setup(h.client, *plan);
  ASSERT_TRUE(applied) << applied.error().describe();
  EXPECT_EQ(h.fc.params["EKF2_OF_CTRL"].first, 1);
  EXPECT_EQ(h.fc.params["EKF2_OF_QMIN"].first, 50);
  EXPECT_EQ(applied->size(), 2u);
}

TEST(FcSetup, MissingParametersBlockApplyAndRejectedWritesAreReported) {
  Harness h(Firmware::kArduPilot);
  h.fc.params = {{"FLOW_TYPE", {0, MAV_PARAM_TYPE_INT8}}};
  auto plan = plan_fc_setup(
      h.client,
      {.firmware = Firmware::kArduPilot, .mode = "optical_flow", .companion_rangefinder = false});
  ASSERT_TRUE(plan);
  EXPECT_EQ(plan->missing,
            (std::vector<std::string>{"EK3_SRC1_VELXY", "EK3_SRC1_POSXY", "EK3_SRC1_POSZ"}));
  auto applied = apply_fc_setup(h.client, *plan);
  ASSERT_FALSE(applied);
  EXPECT_NE(applied.error().message.find("EK3_SRC1_VELXY"), std::string::npos);
  EXPECT_EQ(h.fc.sets, 0);

  h.fc.read_only = {"FLOW_TYPE"};
  auto w = h.client.write("FLOW_TYPE", 5, MAV_PARAM_TYPE_INT8);
  ASSERT_FALSE(w);
  EXPECT_NE(w.error().message.find("reads back 0"), std::string::npos) << w.error().message;
  auto unknown = h.client.read("NO_SUCH_PARAM");
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().code, ErrorCode::kNotFound);
  EXPECT_FALSE(h.client.read("THIS_NAME_IS_TOO_LONG"));
}

}  // namespace
}  // namespace vn::mavlink
