#pragma once
/// @file model_subscriber.hpp
/// Robot side: follow a skill's current model and evaluate x_dot = f(x) inside a control loop.
///
/// A ModelSubscriber owns a DDS reader of the model topic (RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1
/// per skill, so the current version arrives at once when a daemon has one) and a receive
/// thread. Every sample of its skill is validated (dds::FromWire, stability required); a model
/// that fails is dropped with an error log and counted, never swapped in. Valid models become
/// current through an atomic pointer swap; an optional version pin keeps one version only.
/// Any valid version other than the current one is swapped in, older ones included: the daemon
/// republishes an older version on rollback. A repeat of the current version (a restarted
/// daemon republishing it) is not swapped again: versions are immutable.
///
/// When the skill's model instance is disposed (the operator deleted the skill) or its writers
/// are gone (the daemon stopped), the subscriber logs it and KEEPS the current model: a robot in
/// the middle of a motion goes on with the last valid policy; a new version replaces it as usual.
///
/// Control threads do not touch the subscriber's pointer on every cycle: each creates a
/// ModelEvaluator, whose Evaluate() is noexcept, allocation-free and lock-free on the hot path
/// (one relaxed atomic load of the subscriber's generation counter). When the generation
/// changed, the evaluator picks up the new model (one atomic shared_ptr load and a workspace
/// allocation, once per version) before evaluating.

#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "attractor/dds/entity.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"

namespace attractor::client {

/// One received, validated model version, immutable once published to readers.
struct LoadedModel {
  core::ModelFile file;  ///< Parameters and metadata (skill, version, parent, created_at...).
  core::LpvDs ds;        ///< Ready to evaluate (Cholesky factors precomputed).
  std::uint64_t version() const { return file.metadata.version; }
};

struct ModelSubscriberOptions {
  std::string skill;  ///< Required, a valid skill name (core::ValidateSkillName).
  /// Accept only this version (others are ignored); unset = follow the newest published.
  std::optional<std::uint64_t> pin_version;
  /// Called on the receive thread after every swap, with the new current model.
  std::function<void(const std::shared_ptr<const LoadedModel>&)> on_model;
  /// Called on the receive thread for every rejected sample, with the reason.
  std::function<void(const std::string&)> on_rejected;
  /// Called on the receive thread for every sample of this skill that leaves the current model
  /// as it is without being a rejection, with the reason: a valid version other than the pin,
  /// the current version again, or a dispose / no-writers notice.
  std::function<void(const std::string&)> on_ignored;
  /// @throws core::InvalidArgument naming the field.
  void Validate() const;
};

class ModelSubscriber {
 public:
  /// Creates the reader and starts the receive thread. `participant` must outlive this object.
  ModelSubscriber(const dds::Participant& participant, ModelSubscriberOptions options);
  ~ModelSubscriber();  ///< Stops and joins the receive thread.
  ModelSubscriber(const ModelSubscriber&) = delete;
  ModelSubscriber& operator=(const ModelSubscriber&) = delete;

  /// The current model, or null before the first one. Thread safe.
  std::shared_ptr<const LoadedModel> Current() const;
  /// Increases by one on every swap (0 before the first model). Lock-free.
  std::uint64_t generation() const noexcept;
  /// Blocks until a model with version >= min_version is current, or timeout (no polling: a
  /// condition variable signalled by the receive thread). Returns the model or null on timeout.
  std::shared_ptr<const LoadedModel> WaitForModel(std::chrono::nanoseconds timeout,
                                                  std::uint64_t min_version = 1) const;
  /// Samples rejected so far (invalid or unstable models of this skill).
  std::uint64_t rejected() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  friend class ModelEvaluator;
};

/// Per control thread: evaluates the subscriber's current model. Not thread safe itself (one per
/// thread); many evaluators may share one subscriber.
class ModelEvaluator {
 public:
  explicit ModelEvaluator(const ModelSubscriber& subscriber);

  /// x_dot = f(x) of the current model into xdot (size M). Returns false (xdot set to zero) when
  /// there is no model yet or x has the wrong size. noexcept; allocation-free unless the model
  /// changed since the previous call.
  bool Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x,
                Eigen::Ref<Eigen::VectorXd> xdot) noexcept;
  /// Version used by the last Evaluate (0 = none).
  std::uint64_t version() const noexcept;
  /// The model used by the last Evaluate (null = none).
  const std::shared_ptr<const LoadedModel>& model() const noexcept { return model_; }

 private:
  const ModelSubscriber* subscriber_;
  std::uint64_t generation_ = 0;
  std::shared_ptr<const LoadedModel> model_;
  std::unique_ptr<core::LpvDsWorkspace> workspace_;
};

}  // namespace attractor::client
