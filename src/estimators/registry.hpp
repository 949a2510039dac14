#pragma once
// Estimator registry: key → factory. Keys equal each class's kId (a contract test checks it) and
// every config mode maps to a key (estimator_id_for_mode).

#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "estimators/base.hpp"

namespace vn::estimators {

/// Builds an estimator from params, or says why it cannot.
using EstimatorFactory = std::function<Result<std::unique_ptr<Estimator>>(const EstimatorParams&)>;

/// Map from estimator id to factory; entries can be marked unavailable (with the reason) for
/// modes whose engine is not part of this build, so listings and errors can say so.
class EstimatorRegistry {
 public:
  /// Registers a factory under `id`; a duplicate id is an error.
  Status add(std::string id, EstimatorFactory factory);
  /// Registers T under T::kId. T provides `static Result<std::unique_ptr<T>> create(const
  /// EstimatorParams&)`, or a constructor from EstimatorParams, or a default constructor.
  template <class T>
  Status add() {
    return add(std::string(T::kId),
               [](const EstimatorParams& params) -> Result<std::unique_ptr<Estimator>> {
                 if constexpr (requires { T::create(params); }) {
                   auto made = T::create(params);
                   if (!made) return tl::unexpected(made.error());
                   return std::unique_ptr<Estimator>(std::move(*made));
                 } else if constexpr (std::is_constructible_v<T, const EstimatorParams&>) {
                   return std::unique_ptr<Estimator>(std::make_unique<T>(params));
                 } else {
                   return std::unique_ptr<Estimator>(std::make_unique<T>());
                 }
               });
  }
  /// Gives an already registered `id` (available or not) a new factory: how a layer above this
  /// one (the app, which may spawn engine processes) makes an unavailable built-in mode real.
  Status replace(std::string_view id, EstimatorFactory factory);
  /// Registers `id` as known but not buildable here; create() returns `reason`.
  Status add_unavailable(std::string id, std::string reason);

  /// Builds the estimator `id`; checks the built object's id() equals `id`.
  [[nodiscard]] Result<std::unique_ptr<Estimator>> create(std::string_view id,
                                                          const EstimatorParams& params) const;
  /// True if `id` is registered (available or not).
  [[nodiscard]] bool contains(std::string_view id) const;
  /// True if `id` is registered with a factory.
  [[nodiscard]] bool available(std::string_view id) const;
  /// Every registered id, in registration order.
  [[nodiscard]] std::vector<std::string> ids() const;

 private:
  struct Entry {
    std::string id;
    EstimatorFactory factory;        // empty when unavailable
    std::string unavailable_reason;  // why there is no factory
  };
  [[nodiscard]] const Entry* find(std::string_view id) const;
  std::vector<Entry> entries_;
};

/// The registry holding every built-in estimator (built once, read-only).
const EstimatorRegistry& builtin_registry();

/// Registry key of the estimator that runs `mode` ("null" for off).
std::string_view estimator_id_for_mode(Mode mode);

/// Builds the estimator for params.config.mode from the built-in registry.
Result<std::unique_ptr<Estimator>> create_for_mode(const EstimatorParams& params);
/// Builds the estimator for params.config.mode from `registry`.
Result<std::unique_ptr<Estimator>> create_for_mode(const EstimatorRegistry& registry,
                                                   const EstimatorParams& params);

}  // namespace vn::estimators
