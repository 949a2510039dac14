#include "estimators/registry.hpp"

#include <algorithm>

#include "estimators/null_estimator.hpp"
#include "estimators/optical_flow.hpp"

namespace vn::estimators {

Status EstimatorRegistry::add(std::string id, EstimatorFactory factory) {
  if (find(id) != nullptr)
    return fail(ErrorCode::kInvalidArgument, "estimator '{}' registered twice", id);
  if (!factory) return fail(ErrorCode::kInvalidArgument, "estimator '{}': empty factory", id);
  entries_.push_back({std::move(id), std::move(factory), {}});
  return ok();
}

Status EstimatorRegistry::replace(std::string_view id, EstimatorFactory factory) {
  if (!factory) return fail(ErrorCode::kInvalidArgument, "estimator '{}': empty factory", id);
  const auto it =
      std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.id == id; });
  if (it == entries_.end())
    return fail(ErrorCode::kNotFound, "estimator '{}' is not registered", id);
  it->factory = std::move(factory);
  it->unavailable_reason.clear();
  return ok();
}

Status EstimatorRegistry::add_unavailable(std::string id, std::string reason) {
  if (find(id) != nullptr)
    return fail(ErrorCode::kInvalidArgument, "estimator '{}' registered twice", id);
  entries_.push_back({std::move(id), {}, std::move(reason)});
  return ok();
}

const EstimatorRegistry::Entry* EstimatorRegistry::find(std::string_view id) const {
  const auto it =
      std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.id == id; });
  return it == entries_.end() ? nullptr : &*it;
}

Result<std::unique_ptr<Estimator>> EstimatorRegistry::create(std::string_view id,
                                                             const EstimatorParams& params) const {
  const Entry* entry = find(id);
  if (entry == nullptr) {
    std::string known;
    for (const auto& e : entries_) known += (known.empty() ? "" : ", ") + e.id;
    return fail(ErrorCode::kNotFound, "no estimator '{}'; registered: {}", id, known);
  }
  if (!entry->factory) {
    return fail(ErrorCode::kUnavailable, "estimator '{}' is not available in this build: {}", id,
                entry->unavailable_reason);
  }
  auto made = entry->factory(params);
  if (!made) return made;
  if ((*made)->id() != id) {
    return fail(ErrorCode::kInternal, "estimator registered as '{}' reports id '{}'", id,
                (*made)->id());
  }
  return made;
}

bool EstimatorRegistry::contains(std::string_view id) const {
  return find(id) != nullptr;
}

bool EstimatorRegistry::available(std::string_view id) const {
  const Entry* e = find(id);
  return e != nullptr && static_cast<bool>(e->factory);
}

std::vector<std::string> EstimatorRegistry::ids() const {
  std::vector<std::string> out;
  out.reserve(entries_.size());
  for (const auto& e : entries_) out.push_back(e.id);
  return out;
}

namespace {

EstimatorRegistry make_builtin_registry() {
  EstimatorRegistry r;
  // Registration cannot fail here except on a duplicate id, which the contract test catches.
  (void)r.add<NullEstimator>();
  // Modes whose estimator has not landed yet are listed with the reason, so selecting one gives
  // a clear error instead of "unknown estimator" (and health can leave them out).
  (void)r.add<OpticalFlowEstimator>();
  (void)r.add<OpticalFlowNoRangeEstimator>();
  // VIO modes run an engine process; the app layer (app/estimator_registry) replaces these with
  // factories that spawn and supervise it, so this pure registry never depends on shim/.
  (void)r.add_unavailable("vio", "needs the service's engine supervisor (app registry)");
  (void)r.add_unavailable("vio_openvins", "needs the service's engine supervisor (app registry)");
  (void)r.add_unavailable("vio_vins_fusion",
                          "needs the service's engine supervisor (app registry)");
  (void)r.add_unavailable("hybrid", "needs the service's engine supervisor (app registry)");
  return r;
}

}  // namespace

const EstimatorRegistry& builtin_registry() {
  static const EstimatorRegistry registry = make_builtin_registry();
  return registry;
}

std::string_view estimator_id_for_mode(Mode mode) {
  switch (mode) {
    case Mode::kOff:
      return NullEstimator::kId;
    case Mode::kOpticalFlow:
      return "optical_flow";
    case Mode::kOpticalFlowDegraded:
      return "optical_flow_no_range";
    case Mode::kVio:
      return "vio";
    case Mode::kVioOpenvins:
      return "vio_openvins";
    case Mode::kVioVinsFusion:
      return "vio_vins_fusion";
    case Mode::kHybridOfPlusVio:
      return "hybrid";
  }
  return NullEstimator::kId;
}

Result<std::unique_ptr<Estimator>> create_for_mode(const EstimatorParams& params) {
  return create_for_mode(builtin_registry(), params);
}

Result<std::unique_ptr<Estimator>> create_for_mode(const EstimatorRegistry& registry,
                                                   const EstimatorParams& params) {
  return registry.create(estimator_id_for_mode(params.config.mode), params);
}

}  // namespace vn::estimators
