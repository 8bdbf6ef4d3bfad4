#include "attractor/client/model_subscriber.hpp"

#include <spdlog/spdlog.h>

#include <atomic>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <utility>

#include "attractor/dds/convert.hpp"
#include "attractor/dds/qos.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"
#include "wait_internal.hpp"

namespace attractor::client {
namespace {

constexpr dds_attach_t kDataToken = 1;
constexpr dds_attach_t kStopToken = 2;
constexpr std::size_t kTakeBatch = 32;

// Calls a user callback; nothing it throws escapes the receive thread.
template <typename F, typename Arg>
void Notify(const F& callback, const Arg& arg, std::string_view which) {
  if (!callback) return;
  try {
    callback(arg);
  } catch (const std::exception& e) {
    spdlog::error("ModelSubscriber: the {} callback threw: {}", which, e.what());
  } catch (...) {
    spdlog::error("ModelSubscriber: the {} callback threw a non-standard exception", which);
  }
}

}  // namespace

void ModelSubscriberOptions::Validate() const {
  core::ValidateSkillName(skill, "ModelSubscriberOptions.skill");
  ATTRACTOR_THROW_UNLESS(
      !pin_version || *pin_version >= 1,
      "ModelSubscriberOptions.pin_version = " + std::to_string(pin_version.value_or(0)) +
          ": must be >= 1 (versions start at 1)");
}

namespace {

// A reader the identity's DDS permissions do not allow: said in one line, not a time-out.
template <typename Make>
auto Guarded(const std::string& skill, Make make) {
  return dds::CreateOrExplain(make, [&] {
    return "not permitted: the DDS identity \"" + dds::ReadSecurityProfile().name +
           "\" may not read the models of skill \"" + skill +
           "\" (its permissions do not grant it: deploy/security/make-identities.sh DIR "
           "--controller NAME:" +
           skill + ",... makes a controller identity with its skills)";
  });
}

}  // namespace

struct ModelSubscriber::Impl {
  Impl(const dds::Participant& p, ModelSubscriberOptions o)
      : options((o.Validate(), std::move(o))),
        topic(Guarded(options.skill, [&] { return dds::Topic<attractor_msg_Model>(p); })),
        reader(Guarded(options.skill,
                       [&] {
                         return dds::Reader<attractor_msg_Model>(p, topic,
                                                                 dds::ModelSkillQos(options.skill));
                       })),
        data(reader),
        stop(p),
        waitset(p) {
    waitset.Attach(data, kDataToken);
    waitset.Attach(stop, kStopToken);
  }

  void Run();
  void Handle(dds::Sample<attractor_msg_Model>& sample);
  void Reject(const std::string& reason);
  void Ignore(const std::string& reason);
  void Publish(const std::shared_ptr<const LoadedModel>& model);

  const ModelSubscriberOptions options;
  dds::Topic<attractor_msg_Model> topic;
  dds::Reader<attractor_msg_Model> reader;
  dds::ReadCondition data;
  dds::GuardCondition stop;
  dds::WaitSet waitset;

  // The current model: written by the receive thread (under `mutex`, so that WaitForModel's
  // predicate and the swap are ordered), read lock-free by Current() and the evaluators.
  std::atomic<std::shared_ptr<const LoadedModel>> current;
  std::atomic<std::uint64_t> generation{0};
  std::atomic<std::uint64_t> rejected{0};
  std::atomic<bool> stopping{false};
  mutable std::mutex mutex;
  mutable std::condition_variable changed;
  std::thread thread;  // last: started after everything above exists
};

void ModelSubscriber::Impl::Run() {
  while (!stopping.load(std::memory_order_acquire)) {
    try {
      waitset.Wait(internal::kForever);
      if (stopping.load(std::memory_order_acquire)) break;
      for (auto& sample : reader.Take(kTakeBatch)) Handle(sample);
    } catch (const std::exception& e) {
      // A failing DDS call here means the reader or participant is gone: stop rather than spin.
      spdlog::error("ModelSubscriber({}): receive thread stops: {}", options.skill, e.what());
      break;
    }
  }
}

void ModelSubscriber::Impl::Reject(const std::string& reason) {
  rejected.fetch_add(1, std::memory_order_relaxed);
  spdlog::error("ModelSubscriber({}): model rejected: {}", options.skill, reason);
  Notify(options.on_rejected, reason, "on_rejected");
}

void ModelSubscriber::Impl::Ignore(const std::string& reason) {
  spdlog::info("ModelSubscriber({}): {}", options.skill, reason);
  Notify(options.on_ignored, reason, "on_ignored");
}

void ModelSubscriber::Impl::Handle(dds::Sample<attractor_msg_Model>& sample) {
  const attractor_msg_Model& msg = sample.data();
  if (dds::View(msg.skill) != options.skill) return;  // another skill: not ours to judge
  const auto held = current.load(std::memory_order_acquire);
  const std::string keeping =
      held ? "keeping version " + std::to_string(held->version()) : "no model yet";

  if (!sample.valid_data()) {
    const dds_instance_state_t state = sample.info().instance_state;
    if (state == DDS_IST_NOT_ALIVE_DISPOSED) {
      spdlog::warn("ModelSubscriber({}): the skill's model was disposed (skill deleted); {}",
                   options.skill, keeping);
      Notify(options.on_ignored, "model instance disposed (skill deleted); " + keeping,
             "on_ignored");
    } else if (state == DDS_IST_NOT_ALIVE_NO_WRITERS) {
      Ignore("no writer of the skill's model is left (daemon gone); " + keeping);
    }
    return;
  }

  const std::uint64_t version = msg.version;
  const std::string source = "attractor_models sample (skill " + options.skill + ", version " +
                             std::to_string(version) + ")";
  std::shared_ptr<const LoadedModel> model;
  try {
    ATTRACTOR_THROW_UNLESS(version >= 1, source + ": version = 0: must be >= 1");
    core::ModelFile file = dds::FromWire(msg, /*require_stable=*/true, source);
    core::LpvDs ds(file.params);
    model = std::make_shared<const LoadedModel>(LoadedModel{std::move(file), std::move(ds)});
  } catch (const std::exception& e) {
    Reject(e.what());
    return;
  }

  if (options.pin_version && version != *options.pin_version) {
    Ignore("version " + std::to_string(version) + " ignored: pinned to version " +
           std::to_string(*options.pin_version) + "; " + keeping);
    return;
  }
  if (held && held->version() == version) {
    Ignore("version " + std::to_string(version) + " received again (already current)");
    return;
  }
  spdlog::info("ModelSubscriber({}): version {} (parent {}, K = {}) is current", options.skill,
               version, model->file.metadata.parent_version, model->ds.size());
  Publish(model);
}

void ModelSubscriber::Impl::Publish(const std::shared_ptr<const LoadedModel>& model) {
  {
    std::lock_guard<std::mutex> lock(mutex);
    current.store(model, std::memory_order_release);
    generation.fetch_add(1, std::memory_order_release);
  }
  changed.notify_all();
  Notify(options.on_model, model, "on_model");
}

ModelSubscriber::ModelSubscriber(const dds::Participant& participant,
                                 ModelSubscriberOptions options)
    : impl_(std::make_unique<Impl>(participant, std::move(options))) {
  impl_->thread = std::thread([impl = impl_.get()] { impl->Run(); });
}

ModelSubscriber::~ModelSubscriber() {
  impl_->stopping.store(true, std::memory_order_release);
  try {
    impl_->stop.Trigger();
  } catch (const std::exception& e) {
    // The participant is gone already; the receive thread's wait then fails and it stops.
    spdlog::error("ModelSubscriber({}): cannot wake the receive thread: {}", impl_->options.skill,
                  e.what());
  }
  if (impl_->thread.joinable()) impl_->thread.join();
}

std::shared_ptr<const LoadedModel> ModelSubscriber::Current() const {
  return impl_->current.load(std::memory_order_acquire);
}

std::uint64_t ModelSubscriber::generation() const noexcept {
  return impl_->generation.load(std::memory_order_acquire);
}

std::uint64_t ModelSubscriber::rejected() const noexcept {
  return impl_->rejected.load(std::memory_order_relaxed);
}

std::shared_ptr<const LoadedModel> ModelSubscriber::WaitForModel(std::chrono::nanoseconds timeout,
                                                                 std::uint64_t min_version) const {
  std::shared_ptr<const LoadedModel> model;
  const auto ready = [&] {
    model = impl_->current.load(std::memory_order_acquire);
    return model && model->version() >= min_version;
  };
  std::unique_lock<std::mutex> lock(impl_->mutex);
  if (impl_->changed.wait_until(lock, internal::DeadlineAfter(timeout), ready)) return model;
  return nullptr;
}

// ---- ModelEvaluator ------------------------------------------------------------------------

ModelEvaluator::ModelEvaluator(const ModelSubscriber& subscriber) : subscriber_(&subscriber) {}

bool ModelEvaluator::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x,
                              Eigen::Ref<Eigen::VectorXd> xdot) noexcept {
  // Hot path: one relaxed load. The shared_ptr load below synchronises with the swap itself.
  const std::uint64_t generation = subscriber_->impl_->generation.load(std::memory_order_relaxed);
  if (generation != generation_) {
    std::shared_ptr<const LoadedModel> latest =
        subscriber_->impl_->current.load(std::memory_order_acquire);
    if (latest && latest != model_) {
      try {
        const bool fits = workspace_ != nullptr && model_ != nullptr &&
                          model_->ds.dim() == latest->ds.dim() &&
                          model_->ds.size() == latest->ds.size();
        if (!fits) workspace_ = std::make_unique<core::LpvDsWorkspace>(latest->ds);
        model_ = std::move(latest);
        generation_ = generation;
      } catch (...) {
        // Out of memory for the new workspace: keep evaluating the previous model and try again
        // on the next call (generation_ left unchanged).
      }
    } else {
      generation_ = generation;
    }
  }
  if (model_ == nullptr || x.size() != model_->ds.dim() || xdot.size() != x.size()) {
    xdot.setZero();
    return false;
  }
  model_->ds.Evaluate(x, *workspace_, xdot);
  return true;
}

std::uint64_t ModelEvaluator::version() const noexcept {
  return model_ == nullptr ? 0 : model_->version();
}

}  // namespace attractor::client
