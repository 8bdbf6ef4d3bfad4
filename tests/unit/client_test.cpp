// Tests of the robot-side client library, in process over loopback DDS (dds_env.hpp: the
// loopback Cyclone configuration and a domain id of this process's own):
//  - ModelSubscriber: swaps, generations, rollback to an older version, repeats, other skills,
//    the pin, rejected (invalid, unstable) models, the latched model for a late subscriber,
//    dispose / writer gone;
//  - ModelEvaluator: the same numbers as core::LpvDs::Evaluate, no allocation on the hot path,
//    new versions picked up between calls;
//  - BatchPublisher against a responder thread playing the daemon: accepted, rejected with its
//    reason, duplicate, timeout, re-send after a lost batch or a lost ack, the outbox on disk
//    (kept on timeout, re-sent by ResendOutbox after a restart, removed once acknowledged).
// No sleeps: every wait is on a condition with an explicit timeout.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <mutex>
#include <new>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "attractor/client/batch_publisher.hpp"
#include "attractor/client/model_subscriber.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"
#include "counting_allocator.hpp"  // replaces new/delete and malloc: one per program
#include "dds_env.hpp"
#include "exception_message.hpp"
#include "model_fixtures.hpp"

namespace attractor::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using namespace std::chrono_literals;
namespace fs = std::filesystem;
using testing::RandomMatrix;

constexpr auto kTimeout = 10s;  // for things that must happen; generous for a loaded machine

// Runs body on this thread with counting on; returns the allocations it made (operator new
// goes through malloc, so the malloc count is the total).
long CountAllocations(const std::function<void()>& body) {
  return testing::CountAllocations(body).mallocs;
}

// ---------------------------------------------------------------------------------------------
// Fixtures (fixed seeds).

// A QLF-stable model of `skill`: A_k = (W_k - W_k^T) - (L_k L_k^T + 0.5 I), b_k = -A_k x*.
core::ModelFile StableModel(const std::string& skill, std::uint64_t version, int k_count,
                            std::uint64_t seed, int m = 2) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.2, 1.0);
  core::ModelFile model;
  core::LpvDsParameters& p = model.params;
  p.attractor = RandomMatrix(m, 1, rng);
  p.lyapunov = core::LyapunovType::kQlf;
  p.p = Eigen::MatrixXd::Identity(m, m);
  p.stability_margin = 1e-3;
  p.mixture.priors.resize(k_count);
  for (int k = 0; k < k_count; ++k) p.mixture.priors(k) = uniform(rng);
  p.mixture.priors /= p.mixture.priors.sum();
  for (int k = 0; k < k_count; ++k) {
    p.mixture.means.push_back(3.0 * RandomMatrix(m, 1, rng));
    const Eigen::MatrixXd c = RandomMatrix(m, m, rng);
    p.mixture.covariances.push_back(c * c.transpose() + 0.2 * Eigen::MatrixXd::Identity(m, m));
    const Eigen::MatrixXd w = RandomMatrix(m, m, rng);
    const Eigen::MatrixXd l = RandomMatrix(m, m, rng);
    const Eigen::MatrixXd a =
        (w - w.transpose()) - (l * l.transpose() + 0.5 * Eigen::MatrixXd::Identity(m, m));
    p.a.push_back(a);
    p.b.push_back(-a * p.attractor);
  }
  model.metadata.skill = skill;
  model.metadata.version = version;
  model.metadata.parent_version = version - 1;
  model.metadata.created_at_unix_ms = 1700000000000 + static_cast<std::int64_t>(version);
  return model;
}

// Component 0 made unstable: A_0 + A_0^T has a positive eigenvalue.
core::ModelFile UnstableModel(const std::string& skill, std::uint64_t version) {
  core::ModelFile model = StableModel(skill, version, 2, 99);
  Eigen::MatrixXd a(2, 2);
  a << 0.5, 0.0, 0.0, -1.0;
  model.params.a[0] = a;
  model.params.b[0] = -a * model.params.attractor;
  return model;
}

core::Demonstrations SmallDemos(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<core::Trajectory> trajectories;
  for (int i = 0; i < 2; ++i) {
    core::Trajectory t;
    t.id = i;
    const int n = 5 + i;
    t.time = Eigen::VectorXd::LinSpaced(n, 0.0, 0.1 * (n - 1));
    t.position = RandomMatrix(2, n, rng);
    t.velocity = RandomMatrix(2, n, rng);
    trajectories.push_back(std::move(t));
  }
  return core::Demonstrations(std::move(trajectories));
}

void ExpectSameDemos(const core::Demonstrations& a, const core::Demonstrations& b) {
  ASSERT_EQ(a.size(), b.size());
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].id, b[i].id);
    EXPECT_EQ(a[i].time, b[i].time);
    EXPECT_EQ(a[i].position, b[i].position);
    EXPECT_EQ(a[i].velocity, b[i].velocity);
  }
}

template <typename Fn>
std::string InvalidArgumentOf(Fn&& fn) {
  return testing::MessageOf<core::InvalidArgument>(std::forward<Fn>(fn));
}

// Strings reported by callbacks on another thread, with a wait for the n-th.
class Events {
 public:
  void Add(std::string s) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      items_.push_back(std::move(s));
    }
    changed_.notify_all();
  }
  /// True when at least n events arrived within the timeout.
  bool WaitFor(std::size_t n, std::chrono::nanoseconds timeout = kTimeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, timeout, [&] { return items_.size() >= n; });
  }
  std::vector<std::string> items() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return items_;
  }
  std::size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return items_.size();
  }

 private:
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<std::string> items_;
};

// The daemon's side of the model topic, on its own participant: a writer per skill, in the
// skill's partition, as the daemon's.
class ModelPublisher {
 public:
  explicit ModelPublisher(dds_domainid_t domain) : participant_(domain), topic_(participant_) {}
  void Publish(const core::ModelFile& model) { Write(dds::ToWire(model).get()); }
  void Write(const attractor_msg_Model& msg) { WriterOf(dds::View(msg.skill)).Write(msg); }
  void Dispose(const core::ModelFile& model) {
    const auto msg = dds::ToWire(model);
    WriterOf(dds::View(msg->skill)).Dispose(msg.get());
  }

 private:
  const dds::Writer<attractor_msg_Model>& WriterOf(std::string_view skill) {
    const std::string name(skill);
    auto it = writers_.find(name);
    if (it == writers_.end()) {
      it = writers_.try_emplace(name, participant_, topic_, dds::ModelSkillQos(name)).first;
    }
    return it->second;
  }

  dds::Participant participant_;
  dds::Topic<attractor_msg_Model> topic_;
  std::map<std::string, dds::Writer<attractor_msg_Model>> writers_;
};

class ClientTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { attractor::testing::UseLoopbackConfig(); }

  const dds_domainid_t domain_ = attractor::testing::UniqueTestDomain();
  dds::Participant participant_{domain_};
};

// ---------------------------------------------------------------------------------------------
// ModelSubscriber

TEST(ClientOptionsTest, SubscriberOptionsNameTheField) {
  ModelSubscriberOptions options;
  EXPECT_EQ(InvalidArgumentOf([&] { options.Validate(); }),
            "ModelSubscriberOptions.skill = \"\": must have 1..64 characters (has 0)");
  options.skill = "reach";
  options.pin_version = 0;
  EXPECT_EQ(InvalidArgumentOf([&] { options.Validate(); }),
            "ModelSubscriberOptions.pin_version = 0: must be >= 1 (versions start at 1)");
  options.pin_version = 4;
  EXPECT_NO_THROW(options.Validate());
}

TEST_F(ClientTest, SubscriberSwapsInNewVersionsRollbacksButNotRepeats) {
  Events models, ignored;
  ModelSubscriberOptions options;
  options.skill = "reach";
  options.on_model = [&](const std::shared_ptr<const LoadedModel>& m) {
    models.Add(std::to_string(m->version()));
  };
  options.on_ignored = [&](const std::string& why) { ignored.Add(why); };
  ModelSubscriber subscriber(participant_, options);
  EXPECT_EQ(subscriber.Current(), nullptr);
  EXPECT_EQ(subscriber.generation(), 0u);
  EXPECT_EQ(subscriber.WaitForModel(0ms), nullptr);  // a timeout is a value, not an error

  ModelPublisher daemon(domain_);
  const core::ModelFile v1 = StableModel("reach", 1, 2, 1);
  daemon.Publish(v1);
  const auto got1 = subscriber.WaitForModel(kTimeout);
  ASSERT_NE(got1, nullptr);
  EXPECT_EQ(got1->version(), 1u);
  EXPECT_EQ(subscriber.generation(), 1u);
  EXPECT_EQ(subscriber.Current(), got1);
  EXPECT_EQ(got1->file.metadata.skill, "reach");
  EXPECT_EQ(got1->ds.parameters().a[1], v1.params.a[1]);
  EXPECT_EQ(got1->ds.parameters().mixture.covariances[0], v1.params.mixture.covariances[0]);

  const core::ModelFile v2 = StableModel("reach", 2, 4, 2);
  daemon.Publish(v2);
  const auto got2 = subscriber.WaitForModel(kTimeout, 2);
  ASSERT_NE(got2, nullptr);
  EXPECT_EQ(got2->version(), 2u);
  EXPECT_EQ(got2->file.metadata.parent_version, 1u);
  EXPECT_EQ(got2->ds.size(), 4);
  EXPECT_EQ(subscriber.generation(), 2u);
  EXPECT_EQ(got1->version(), 1u);  // a reader holding the old version keeps it intact

  // Rollback: the daemon republishes version 1, which becomes current again.
  daemon.Publish(v1);
  ASSERT_TRUE(models.WaitFor(3));
  EXPECT_EQ(subscriber.Current()->version(), 1u);
  EXPECT_EQ(subscriber.generation(), 3u);

  // The current version again (a restarted daemon): not swapped, reported as ignored.
  daemon.Publish(v1);
  ASSERT_TRUE(ignored.WaitFor(1));
  EXPECT_THAT(ignored.items()[0], HasSubstr("version 1 received again"));
  EXPECT_EQ(subscriber.generation(), 3u);
  EXPECT_THAT(models.items(), ElementsAre("1", "2", "1"));
  EXPECT_EQ(subscriber.rejected(), 0u);
}

TEST_F(ClientTest, SubscriberIgnoresOtherSkillsSilently) {
  Events ignored, rejected;
  ModelSubscriberOptions options;
  options.skill = "reach";
  options.on_ignored = [&](const std::string& why) { ignored.Add(why); };
  options.on_rejected = [&](const std::string& why) { rejected.Add(why); };
  ModelSubscriber subscriber(participant_, options);
  ModelPublisher daemon(domain_);
  daemon.Publish(StableModel("pour", 5, 2, 3));
  daemon.Publish(UnstableModel("pour", 6));  // not ours: not even judged
  daemon.Publish(StableModel("reach", 1, 2, 4));
  ASSERT_NE(subscriber.WaitForModel(kTimeout), nullptr);
  daemon.Publish(StableModel("pour", 7, 2, 5));
  daemon.Publish(StableModel("reach", 2, 2, 6));
  // Once version 2 is current, everything written before version 1 has been handled.
  const auto current = subscriber.WaitForModel(kTimeout, 2);
  ASSERT_NE(current, nullptr);
  EXPECT_EQ(current->file.metadata.skill, "reach");
  EXPECT_EQ(subscriber.generation(), 2u);
  EXPECT_EQ(subscriber.rejected(), 0u);
  EXPECT_EQ(ignored.size(), 0u);
  EXPECT_EQ(rejected.size(), 0u);
}

TEST_F(ClientTest, PinnedSubscriberKeepsOnlyThePinnedVersion) {
  Events ignored;
  ModelSubscriberOptions options;
  options.skill = "reach";
  options.pin_version = 2;
  options.on_ignored = [&](const std::string& why) { ignored.Add(why); };
  ModelSubscriber subscriber(participant_, options);
  ModelPublisher daemon(domain_);

  daemon.Publish(StableModel("reach", 1, 2, 7));
  ASSERT_TRUE(ignored.WaitFor(1));
  EXPECT_THAT(ignored.items()[0], HasSubstr("version 1 ignored: pinned to version 2"));
  EXPECT_EQ(subscriber.Current(), nullptr);
  EXPECT_EQ(subscriber.generation(), 0u);

  daemon.Publish(StableModel("reach", 2, 3, 8));
  const auto pinned = subscriber.WaitForModel(kTimeout);
  ASSERT_NE(pinned, nullptr);
  EXPECT_EQ(pinned->version(), 2u);

  daemon.Publish(StableModel("reach", 3, 2, 9));
  ASSERT_TRUE(ignored.WaitFor(2));
  EXPECT_THAT(ignored.items()[1], HasSubstr("version 3 ignored: pinned to version 2"));
  EXPECT_EQ(subscriber.Current()->version(), 2u);
  EXPECT_EQ(subscriber.generation(), 1u);
  EXPECT_EQ(subscriber.rejected(), 0u);
}

TEST_F(ClientTest, InvalidAndUnstableModelsAreRejectedCountedAndNeverSwappedIn) {
  Events rejected, models;
  ModelSubscriberOptions options;
  options.skill = "reach";
  options.on_rejected = [&](const std::string& why) { rejected.Add(why); };
  options.on_model = [&](const std::shared_ptr<const LoadedModel>& m) {
    models.Add(std::to_string(m->version()));
  };
  ModelSubscriber subscriber(participant_, options);
  ModelPublisher daemon(domain_);

  daemon.Publish(UnstableModel("reach", 1));
  ASSERT_TRUE(rejected.WaitFor(1));
  EXPECT_THAT(rejected.items()[0],
              HasSubstr("attractor_models sample (skill reach, version 1): model is not stable: "
                        "component 0"));

  {  // A NaN in A_0.
    auto msg = dds::ToWire(StableModel("reach", 2, 2, 10));
    msg->A._buffer[0] = std::numeric_limits<double>::quiet_NaN();
    daemon.Write(msg.get());
  }
  ASSERT_TRUE(rejected.WaitFor(2));
  EXPECT_THAT(rejected.items()[1], HasSubstr("version 2): A[0] = nan: must be finite"));

  {  // A column-major message.
    auto msg = dds::ToWire(StableModel("reach", 3, 2, 11));
    dds_free(msg->layout);
    msg->layout = dds::DupString("column-major");
    daemon.Write(msg.get());
  }
  ASSERT_TRUE(rejected.WaitFor(3));
  EXPECT_THAT(rejected.items()[2], HasSubstr("layout = \"column-major\": must be \"row-major\""));

  daemon.Publish(StableModel("reach", 0, 2, 12));  // versions start at 1
  ASSERT_TRUE(rejected.WaitFor(4));
  EXPECT_THAT(rejected.items()[3], HasSubstr("version = 0: must be >= 1"));

  EXPECT_EQ(subscriber.Current(), nullptr);
  EXPECT_EQ(subscriber.generation(), 0u);
  EXPECT_EQ(subscriber.rejected(), 4u);

  daemon.Publish(StableModel("reach", 5, 2, 13));
  const auto current = subscriber.WaitForModel(kTimeout);
  ASSERT_NE(current, nullptr);
  EXPECT_EQ(current->version(), 5u);
  EXPECT_EQ(subscriber.generation(), 1u);
  EXPECT_EQ(subscriber.rejected(), 4u);
  ASSERT_TRUE(models.WaitFor(1));  // on_model runs after the swap that wakes WaitForModel
  EXPECT_THAT(models.items(), ElementsAre("5"));
}

TEST_F(ClientTest, LateSubscriberGetsTheLatchedModelAtOnce) {
  ModelPublisher daemon(domain_);
  daemon.Publish(StableModel("reach", 2, 2, 14));
  daemon.Publish(StableModel("reach", 3, 3, 15));  // KEEP_LAST 1: only this one is latched
  ModelSubscriberOptions options;
  options.skill = "reach";
  ModelSubscriber subscriber(participant_, options);
  const auto current = subscriber.WaitForModel(kTimeout);
  ASSERT_NE(current, nullptr);
  EXPECT_EQ(current->version(), 3u);
  EXPECT_EQ(subscriber.generation(), 1u);
}

TEST_F(ClientTest, WaitForModelWaitsForTheMinimumVersion) {
  ModelPublisher daemon(domain_);
  ModelSubscriberOptions options;
  options.skill = "reach";
  ModelSubscriber subscriber(participant_, options);
  daemon.Publish(StableModel("reach", 1, 2, 16));
  ASSERT_NE(subscriber.WaitForModel(kTimeout), nullptr);
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(subscriber.WaitForModel(50ms, 2), nullptr);  // version 1 is not enough
  EXPECT_GE(std::chrono::steady_clock::now() - start, 50ms);
  std::thread later([&] { daemon.Publish(StableModel("reach", 2, 2, 17)); });
  const auto v2 = subscriber.WaitForModel(kTimeout, 2);
  later.join();
  ASSERT_NE(v2, nullptr);
  EXPECT_EQ(v2->version(), 2u);
}

TEST_F(ClientTest, SubscriberKeepsItsModelWhenTheSkillIsDisposedOrTheDaemonGoes) {
  Events ignored;
  ModelSubscriberOptions options;
  options.skill = "reach";
  options.on_ignored = [&](const std::string& why) { ignored.Add(why); };
  ModelSubscriber subscriber(participant_, options);
  auto daemon = std::make_unique<ModelPublisher>(domain_);
  const core::ModelFile v1 = StableModel("reach", 1, 2, 18);
  daemon->Publish(v1);
  ASSERT_NE(subscriber.WaitForModel(kTimeout), nullptr);

  daemon->Dispose(v1);  // the operator deleted the skill
  ASSERT_TRUE(ignored.WaitFor(1));
  EXPECT_THAT(ignored.items()[0],
              HasSubstr("model instance disposed (skill deleted); keeping version 1"));
  EXPECT_EQ(subscriber.Current()->version(), 1u);

  daemon->Publish(StableModel("reach", 2, 2, 19));  // the skill learned anew
  ASSERT_NE(subscriber.WaitForModel(kTimeout, 2), nullptr);

  daemon.reset();  // the daemon goes away
  ASSERT_TRUE(ignored.WaitFor(2));
  EXPECT_THAT(ignored.items()[1], HasSubstr("no writer of the skill's model is left"));
  EXPECT_THAT(ignored.items()[1], HasSubstr("keeping version 2"));
  EXPECT_EQ(subscriber.Current()->version(), 2u);
  EXPECT_EQ(subscriber.generation(), 2u);
}

TEST_F(ClientTest, CallbackThatThrowsDoesNotStopTheReceiveThread) {
  ModelSubscriberOptions options;
  options.skill = "reach";
  options.on_model = [](const std::shared_ptr<const LoadedModel>&) {
    throw std::runtime_error("user code failed");
  };
  ModelSubscriber subscriber(participant_, options);
  ModelPublisher daemon(domain_);
  daemon.Publish(StableModel("reach", 1, 2, 20));
  ASSERT_NE(subscriber.WaitForModel(kTimeout), nullptr);
  daemon.Publish(StableModel("reach", 2, 2, 21));
  ASSERT_NE(subscriber.WaitForModel(kTimeout, 2), nullptr);
}

// ---------------------------------------------------------------------------------------------
// ModelEvaluator

TEST_F(ClientTest, EvaluatorMatchesLpvDsAndAllocatesNothingOnTheHotPath) {
  ModelSubscriberOptions options;
  options.skill = "reach";
  ModelSubscriber subscriber(participant_, options);
  ModelEvaluator evaluator(subscriber);

  Eigen::VectorXd x = Eigen::Vector2d(0.3, -0.7);
  Eigen::VectorXd xdot = Eigen::Vector2d(5.0, 5.0);
  EXPECT_FALSE(evaluator.Evaluate(x, xdot));  // no model yet
  EXPECT_EQ(xdot, Eigen::Vector2d::Zero());
  EXPECT_EQ(evaluator.version(), 0u);
  EXPECT_EQ(evaluator.model(), nullptr);

  ModelPublisher daemon(domain_);
  const core::ModelFile v1 = StableModel("reach", 1, 3, 22);
  daemon.Publish(v1);
  ASSERT_NE(subscriber.WaitForModel(kTimeout), nullptr);

  std::mt19937_64 rng(23);
  const Eigen::MatrixXd points = 4.0 * RandomMatrix(2, 200, rng);
  const core::LpvDs reference1(v1.params);
  for (int i = 0; i < points.cols(); ++i) {
    ASSERT_TRUE(evaluator.Evaluate(points.col(i), xdot));
    const Eigen::VectorXd expected = reference1.Evaluate(Eigen::VectorXd(points.col(i)));
    EXPECT_EQ(xdot, expected) << "point " << i;  // the same code on the same numbers: exact
  }
  EXPECT_EQ(evaluator.version(), 1u);
  ASSERT_NE(evaluator.model(), nullptr);
  EXPECT_EQ(evaluator.model()->version(), 1u);

  // Hot path: many evaluations, no allocation at all on this thread.
  double sum = 0.0;
  const long allocations = CountAllocations([&] {
    for (int r = 0; r < 50; ++r) {
      for (int i = 0; i < points.cols(); ++i) {
        evaluator.Evaluate(points.col(i), xdot);
        sum += xdot(0);
      }
    }
  });
  EXPECT_EQ(allocations, 0);
  EXPECT_TRUE(std::isfinite(sum));
  // The counter does see this thread's allocations (the check above can fail).
  EXPECT_GT(CountAllocations([] {
              Eigen::VectorXd v(1000);
              v.setZero();
            }),
            0);

  // Wrong sizes: false and zeros, no crash.
  Eigen::VectorXd x3 = Eigen::Vector3d(1.0, 2.0, 3.0);
  Eigen::VectorXd xdot3 = Eigen::Vector3d(1.0, 1.0, 1.0);
  EXPECT_FALSE(evaluator.Evaluate(x3, xdot3));
  EXPECT_EQ(xdot3, Eigen::Vector3d::Zero());

  // A new version (another K) is picked up by the next call.
  const core::ModelFile v2 = StableModel("reach", 2, 5, 24);
  daemon.Publish(v2);
  ASSERT_NE(subscriber.WaitForModel(kTimeout, 2), nullptr);
  const core::LpvDs reference2(v2.params);
  ASSERT_TRUE(evaluator.Evaluate(points.col(0), xdot));
  EXPECT_EQ(evaluator.version(), 2u);
  EXPECT_EQ(xdot, reference2.Evaluate(Eigen::VectorXd(points.col(0))));
  const long after_swap = CountAllocations([&] {
    for (int i = 0; i < points.cols(); ++i) evaluator.Evaluate(points.col(i), xdot);
  });
  EXPECT_EQ(after_swap, 0);
  for (int i = 0; i < points.cols(); i += 17) {
    evaluator.Evaluate(points.col(i), xdot);
    EXPECT_EQ(xdot, reference2.Evaluate(Eigen::VectorXd(points.col(i)))) << "point " << i;
  }
}

TEST_F(ClientTest, EvaluatorOnAControlThreadFollowsSwapsWithConsistentModels) {
  ModelSubscriberOptions options;
  options.skill = "reach";
  ModelSubscriber subscriber(participant_, options);
  ModelPublisher daemon(domain_);
  std::vector<core::ModelFile> versions;
  for (std::uint64_t v = 1; v <= 3; ++v) {
    versions.push_back(StableModel("reach", v, static_cast<int>(v) + 1, 30 + v));
  }
  daemon.Publish(versions[0]);
  ASSERT_NE(subscriber.WaitForModel(kTimeout), nullptr);

  // The control thread evaluates until it runs on version 3, checking every result against the
  // model the evaluator says it used.
  std::atomic<bool> mismatch{false};
  std::vector<std::uint64_t> seen;
  std::thread control([&] {
    ModelEvaluator evaluator(subscriber);
    Eigen::VectorXd x = Eigen::Vector2d(1.0, -2.0);
    Eigen::VectorXd xdot(2);
    const auto deadline = std::chrono::steady_clock::now() + kTimeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (!evaluator.Evaluate(x, xdot)) continue;
      if (seen.empty() || seen.back() != evaluator.version()) seen.push_back(evaluator.version());
      if (xdot != evaluator.model()->ds.Evaluate(x)) mismatch = true;
      if (evaluator.version() == 3) break;
    }
  });
  daemon.Publish(versions[1]);
  ASSERT_NE(subscriber.WaitForModel(kTimeout, 2), nullptr);
  daemon.Publish(versions[2]);
  control.join();
  EXPECT_FALSE(mismatch);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 3u);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
}

// ---------------------------------------------------------------------------------------------
// BatchPublisher against a responder playing the daemon.

struct Answer {
  attractor_msg_BatchStatus status = attractor_msg_BATCH_STATUS_ACCEPTED;
  std::string reason;
  std::uint64_t model_version = 0;
};

// Answers batches on its own participant. The policy sees every copy of a batch (copy = 1, 2,
// ... per batch id) and returns the answer, or nothing to stay silent. Before each real answer
// it sends two decoys (another sequence number, another robot) that must not match.
class Responder {
 public:
  using Policy = std::function<std::optional<Answer>(const core::DemonstrationBatch&, int copy)>;

  Responder(dds_domainid_t domain, Policy policy)
      : policy_(std::move(policy)),
        participant_(domain),
        batch_topic_(participant_),
        batches_(participant_, batch_topic_, dds::BatchReaderQos()),
        ack_topic_(participant_),
        acks_(participant_, ack_topic_, dds::AckQos("*")),  // every robot
        data_(batches_),
        stop_(participant_),
        waitset_(participant_) {
    waitset_.Attach(data_, 1);
    waitset_.Attach(stop_, 2);
    thread_ = std::thread([this] { Run(); });
  }
  ~Responder() {
    stopping_ = true;
    stop_.Trigger();
    thread_.join();
  }

  /// Sends an answer for `batch` now (e.g. a late ack).
  void Send(const core::DemonstrationBatch& batch, const Answer& answer) {
    attractor_msg_BatchAck ack{};
    const std::string frame;
    ack.header.stamp = dds::WireNow();
    ack.header.frame_id = dds::BorrowString(frame);
    ack.skill = dds::BorrowString(batch.skill);
    ack.robot = dds::BorrowString(batch.id.robot);
    ack.epoch = batch.id.epoch;
    ack.sequence_number = batch.id.sequence;
    ack.status = answer.status;
    ack.reason = dds::BorrowString(answer.reason);
    ack.model_version = answer.model_version;
    acks_.Write(ack);
  }

  /// Every copy received so far, in arrival order.
  std::vector<core::DemonstrationBatch> received() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return received_;
  }
  std::vector<std::string> frame_ids() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return frame_ids_;
  }
  bool WaitForCopies(std::size_t n) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, kTimeout, [&] { return received_.size() >= n; });
  }

 private:
  void Run() {
    while (!stopping_) {
      waitset_.Wait(std::chrono::nanoseconds::max());
      for (auto& sample : batches_.Take()) {
        if (!sample.valid_data()) continue;
        const core::DemonstrationBatch batch = dds::FromWire(sample.data());
        const std::string key =
            core::BatchLabel(batch.skill, batch.id.robot, batch.id.epoch, batch.id.sequence);
        const int copy = ++copies_[key];
        {
          std::lock_guard<std::mutex> lock(mutex_);
          received_.push_back(batch);
          frame_ids_.emplace_back(dds::View(sample.data().header.frame_id));
        }
        changed_.notify_all();
        const std::optional<Answer> answer = policy_(batch, copy);
        if (!answer) continue;
        core::DemonstrationBatch decoy = batch;
        decoy.id.sequence += 1000;
        Send(decoy, {attractor_msg_BATCH_STATUS_REJECTED, "decoy: another sequence", 0});
        decoy = batch;
        decoy.id.robot = "someone-else";
        Send(decoy, {attractor_msg_BATCH_STATUS_REJECTED, "decoy: another robot", 0});
        Send(batch, *answer);
      }
    }
  }

  Policy policy_;
  dds::Participant participant_;
  dds::Topic<attractor_msg_DemonstrationBatch> batch_topic_;
  dds::Reader<attractor_msg_DemonstrationBatch> batches_;
  dds::Topic<attractor_msg_BatchAck> ack_topic_;
  dds::Writer<attractor_msg_BatchAck> acks_;
  dds::ReadCondition data_;
  dds::GuardCondition stop_;
  dds::WaitSet waitset_;
  std::atomic<bool> stopping_{false};
  std::map<std::string, int> copies_;  // receive thread only
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<core::DemonstrationBatch> received_;
  std::vector<std::string> frame_ids_;
  std::thread thread_;
};

Responder::Policy Always(attractor_msg_BatchStatus status, std::string reason = "",
                         std::uint64_t model_version = 0) {
  return [=](const core::DemonstrationBatch&, int) {
    return std::optional<Answer>(Answer{status, reason, model_version});
  };
}

BatchPublisherOptions PublisherOptions(const std::string& robot = "robot-1") {
  BatchPublisherOptions options;
  options.robot = robot;
  options.epoch = 77;
  options.resend_interval = 50ms;
  return options;
}

// A fresh, empty folder for one test's outbox.
fs::path TestDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::temp_directory_path() /
                       ("attractor_client_test_" + std::to_string(getpid()) + "_" + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<fs::path> OutboxFiles(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() == ".pb") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

TEST(ClientOptionsTest, PublisherOptionsAndAckStatusNames) {
  BatchPublisherOptions options;
  EXPECT_EQ(InvalidArgumentOf([&] { options.Validate(); }),
            "BatchPublisherOptions.robot = \"\": must have 1..128 characters (has 0)");
  options.robot = "robot 1";
  EXPECT_THAT(InvalidArgumentOf([&] { options.Validate(); }),
              HasSubstr("BatchPublisherOptions.robot = \"robot 1\": must use only printable"));
  options.robot = "robot-1";
  options.resend_interval = 0ms;
  EXPECT_EQ(InvalidArgumentOf([&] { options.Validate(); }),
            "BatchPublisherOptions.resend_interval = 0 ms: must be > 0");
  options.resend_interval = 1ms;
  EXPECT_NO_THROW(options.Validate());
  EXPECT_EQ(ToString(AckStatus::kAccepted), "accepted");
  EXPECT_EQ(ToString(AckStatus::kDuplicate), "duplicate");
  EXPECT_EQ(ToString(AckStatus::kRejected), "rejected");
  EXPECT_EQ(ToString(AckStatus::kTimeout), "timeout");
}

TEST_F(ClientTest, SubmitIsAcceptedWithIncreasingSequenceNumbers) {
  Responder daemon(domain_, Always(attractor_msg_BATCH_STATUS_ACCEPTED, "", 4));
  BatchPublisherOptions options = PublisherOptions();
  options.first_sequence = 10;
  options.frame_id = "table";
  BatchPublisher publisher(participant_, options);
  EXPECT_EQ(publisher.epoch(), 77u);
  EXPECT_EQ(publisher.next_sequence(), 10u);

  const core::Demonstrations demos = SmallDemos(1);
  const AckResult first = publisher.Submit("reach", demos, kTimeout);
  EXPECT_EQ(first.status, AckStatus::kAccepted) << first.reason;
  EXPECT_EQ(first.reason, "");
  EXPECT_EQ(first.model_version, 4u);
  EXPECT_EQ(first.sends, 1);
  EXPECT_FALSE(first.resent);
  EXPECT_EQ(first.id, (core::BatchId{"robot-1", 77, 10}));
  EXPECT_EQ(first.skill, "reach");

  const AckResult second = publisher.Submit("reach", SmallDemos(2), kTimeout);
  EXPECT_EQ(second.status, AckStatus::kAccepted);
  EXPECT_EQ(second.id.sequence, 11u);
  EXPECT_EQ(publisher.next_sequence(), 12u);

  const auto received = daemon.received();
  ASSERT_EQ(received.size(), 2u);
  EXPECT_EQ(received[0].skill, "reach");
  EXPECT_EQ(received[0].id, first.id);
  ExpectSameDemos(received[0].demonstrations, demos);
  EXPECT_THAT(daemon.frame_ids(), ElementsAre("table", "table"));

  // An explicit id of this robot is used as given and moves the sequence on.
  const AckResult explicit_id =
      publisher.Submit("reach", demos, kTimeout, core::BatchId{"robot-1", 77, 20});
  EXPECT_EQ(explicit_id.id, (core::BatchId{"robot-1", 77, 20}));
  EXPECT_EQ(publisher.next_sequence(), 21u);
}

TEST_F(ClientTest, WithoutVelocitiesTheReceiverDerivesThem) {
  Responder daemon(domain_, Always(attractor_msg_BATCH_STATUS_ACCEPTED));
  BatchPublisherOptions options = PublisherOptions();
  options.send_velocities = false;
  BatchPublisher publisher(participant_, options);
  const core::Demonstrations demos = SmallDemos(3);
  ASSERT_EQ(publisher.Submit("reach", demos, kTimeout).status, AckStatus::kAccepted);
  const auto received = daemon.received();
  ASSERT_EQ(received.size(), 1u);
  for (int i = 0; i < demos.size(); ++i) {
    EXPECT_EQ(received[0].demonstrations[i].position, demos[i].position);
    EXPECT_EQ(received[0].demonstrations[i].velocity,
              core::DeriveVelocities(demos[i].position, demos[i].time));
  }
}

TEST_F(ClientTest, RejectedBatchCarriesTheReasonAndLeavesTheOutbox) {
  const fs::path outbox = TestDir();
  const std::string reason = "trajectories[0].time has 5 samples: must have >= 10";
  Responder daemon(domain_, Always(attractor_msg_BATCH_STATUS_REJECTED, reason));
  BatchPublisherOptions options = PublisherOptions();
  options.outbox_dir = outbox;
  BatchPublisher publisher(participant_, options);
  const AckResult result = publisher.Submit("reach", SmallDemos(4), kTimeout);
  EXPECT_EQ(result.status, AckStatus::kRejected);
  EXPECT_EQ(result.reason, reason);
  EXPECT_EQ(result.sends, 1);
  EXPECT_TRUE(OutboxFiles(outbox).empty());  // answered: nothing left to re-send
}

// UNAVAILABLE is not final: re-sent until accepted, and the outbox copy is kept meanwhile.
TEST_F(ClientTest, UnavailableIsResentUntilAcceptedAndReportedWhenItLasts) {
  const fs::path outbox = TestDir();
  BatchPublisherOptions options = PublisherOptions();
  options.outbox_dir = outbox;
  BatchPublisher publisher(participant_, options);
  {
    Responder daemon(domain_, [](const core::DemonstrationBatch&, int copy) {
      return std::optional<Answer>(copy < 3 ? Answer{attractor_msg_BATCH_STATUS_UNAVAILABLE,
                                                     "not stored, re-send later: disk is full", 0}
                                            : Answer{attractor_msg_BATCH_STATUS_ACCEPTED, "", 0});
    });
    const AckResult result = publisher.Submit("reach", SmallDemos(4), kTimeout);
    EXPECT_EQ(result.status, AckStatus::kAccepted) << result.reason;
    EXPECT_GE(result.sends, 3);
    EXPECT_TRUE(OutboxFiles(outbox).empty());
  }

  // A daemon that stays unable: kUnavailable with its reason, the batch kept in the outbox.
  Responder full(domain_, Always(attractor_msg_BATCH_STATUS_UNAVAILABLE, "disk is full"));
  const AckResult lasting = publisher.Submit("grasp", SmallDemos(5), 400ms);
  EXPECT_EQ(lasting.status, AckStatus::kUnavailable);
  EXPECT_THAT(lasting.reason, HasSubstr("could not store it until the timeout"));
  EXPECT_THAT(lasting.reason, HasSubstr("disk is full"));
  EXPECT_THAT(lasting.reason, HasSubstr("kept in the outbox"));
  EXPECT_EQ(OutboxFiles(outbox).size(), 1u);
  EXPECT_EQ(ToString(AckStatus::kUnavailable), "unavailable");
}

TEST_F(ClientTest, DuplicateOfAFirstSendIsReportedAsDuplicate) {
  Responder daemon(domain_, Always(attractor_msg_BATCH_STATUS_DUPLICATE, "seen before"));
  BatchPublisher publisher(participant_, PublisherOptions());
  const AckResult result = publisher.Submit("reach", SmallDemos(5), kTimeout);
  EXPECT_EQ(result.status, AckStatus::kDuplicate);
  EXPECT_EQ(result.sends, 1);
  EXPECT_FALSE(result.resent);
}

TEST_F(ClientTest, TimeoutWhenNobodyAnswersAfterResending) {
  BatchPublisher publisher(participant_, PublisherOptions());
  const auto start = std::chrono::steady_clock::now();
  const AckResult result = publisher.Submit("reach", SmallDemos(6), 300ms);
  const auto elapsed = std::chrono::steady_clock::now() - start;
  EXPECT_EQ(result.status, AckStatus::kTimeout);
  EXPECT_GE(result.sends, 2);
  EXPECT_TRUE(result.resent);
  EXPECT_THAT(result.reason, HasSubstr("no acknowledgement within the timeout"));
  EXPECT_GE(elapsed, 300ms);
  EXPECT_LT(elapsed, kTimeout);

  // A responder that is there but silent: the same outcome.
  Responder silent(domain_,
                   [](const core::DemonstrationBatch&, int) { return std::optional<Answer>(); });
  const AckResult ignored = publisher.Submit("reach", SmallDemos(7), 200ms);
  EXPECT_EQ(ignored.status, AckStatus::kTimeout);
  EXPECT_GE(ignored.sends, 2);
  ASSERT_TRUE(silent.WaitForCopies(2));
}

TEST_F(ClientTest, LostBatchIsResentUntilAccepted) {
  Responder daemon(domain_, [](const core::DemonstrationBatch&, int copy) {
    if (copy == 1) return std::optional<Answer>();  // as if the first copy were lost
    return std::optional<Answer>(Answer{attractor_msg_BATCH_STATUS_ACCEPTED, "", 0});
  });
  BatchPublisher publisher(participant_, PublisherOptions());
  const AckResult result = publisher.Submit("reach", SmallDemos(8), kTimeout);
  EXPECT_EQ(result.status, AckStatus::kAccepted);
  EXPECT_EQ(result.sends, 2);
  EXPECT_TRUE(result.resent);
  EXPECT_EQ(daemon.received().size(), 2u);
}

TEST_F(ClientTest, LostAckThenDuplicateMeansAcceptedEarlier) {
  Responder daemon(domain_, [](const core::DemonstrationBatch&, int copy) {
    if (copy == 1) return std::optional<Answer>();  // stored, but the ack is lost
    return std::optional<Answer>(Answer{attractor_msg_BATCH_STATUS_DUPLICATE,
                                        "batch id already accepted (stored batch 7, learned)", 3});
  });
  BatchPublisher publisher(participant_, PublisherOptions());
  const AckResult result = publisher.Submit("reach", SmallDemos(9), kTimeout);
  EXPECT_EQ(result.status, AckStatus::kAccepted);
  EXPECT_TRUE(result.resent);
  EXPECT_TRUE(result.answered_duplicate);
  EXPECT_EQ(result.sends, 2);
  EXPECT_EQ(result.model_version, 3u);
  // Its follow-up (LEARNED) went out with the lost answers and is not sent again: the
  // duplicate's answer is the outcome, at once.
  const std::optional<BatchOutcome> outcome = publisher.WaitForOutcome(result, 0ms);
  ASSERT_TRUE(outcome.has_value());
  EXPECT_EQ(outcome->kind, BatchOutcome::Kind::kLearned);
  EXPECT_EQ(outcome->version, 3u);
}

TEST_F(ClientTest, OutboxKeepsUnacknowledgedBatchesAndResendsThemAfterARestart) {
  const fs::path outbox = TestDir();
  const core::Demonstrations demos1 = SmallDemos(10);
  const core::Demonstrations demos2 = SmallDemos(11);
  core::BatchId id1, id2;
  {  // First run: no daemon; both batches time out and stay on disk.
    BatchPublisherOptions options = PublisherOptions();
    options.outbox_dir = outbox / "nested";  // created when missing
    options.epoch = 5;
    BatchPublisher publisher(participant_, options);
    const AckResult r1 = publisher.Submit("reach", demos1, 100ms);
    const AckResult r2 = publisher.Submit("pour", demos2, 100ms);
    ASSERT_EQ(r1.status, AckStatus::kTimeout);
    ASSERT_EQ(r2.status, AckStatus::kTimeout);
    EXPECT_THAT(r1.reason, HasSubstr("kept in the outbox"));
    id1 = r1.id;
    id2 = r2.id;
  }
  const std::vector<fs::path> files = OutboxFiles(outbox / "nested");
  ASSERT_EQ(files.size(), 2u);
  const core::DemonstrationBatch stored = core::LoadDemonstrations(files[0].string());
  EXPECT_EQ(stored.skill, "reach");
  EXPECT_EQ(stored.id, id1);
  ExpectSameDemos(stored.demonstrations, demos1);
  // A damaged file is reported and left alone, never re-sent.
  const fs::path damaged = outbox / "nested" / "batch-damaged.pb";
  std::ofstream(damaged) << "not a protobuf batch";

  // Second run (a new epoch): the daemon accepts the first and already has the second.
  Responder daemon(domain_, [&](const core::DemonstrationBatch& batch, int) {
    return std::optional<Answer>(Answer{batch.id == id1 ? attractor_msg_BATCH_STATUS_ACCEPTED
                                                        : attractor_msg_BATCH_STATUS_DUPLICATE,
                                        "", 0});
  });
  BatchPublisherOptions options = PublisherOptions();
  options.outbox_dir = outbox / "nested";
  options.epoch = 6;
  BatchPublisher publisher(participant_, options);
  const std::vector<AckResult> results = publisher.ResendOutbox(kTimeout);
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].id, id1);  // oldest first
  EXPECT_EQ(results[0].status, AckStatus::kAccepted);
  EXPECT_EQ(results[0].skill, "reach");
  EXPECT_EQ(results[1].id, id2);
  EXPECT_EQ(results[1].skill, "pour");
  EXPECT_EQ(results[1].status, AckStatus::kAccepted);  // DUPLICATE of an earlier run's send
  EXPECT_TRUE(results[1].resent);
  EXPECT_EQ(results[1].sends, 2);  // the earlier run's send and this one
  const auto received = daemon.received();
  ASSERT_EQ(received.size(), 2u);
  ExpectSameDemos(received[0].demonstrations, demos1);
  EXPECT_EQ(received[1].skill, "pour");

  EXPECT_EQ(OutboxFiles(outbox / "nested"), std::vector<fs::path>{damaged});
  EXPECT_TRUE(publisher.ResendOutbox(kTimeout).empty());
}

TEST_F(ClientTest, AcceptedBatchIsRemovedFromTheOutboxAndALateAckRemovesAnOlderOne) {
  const fs::path outbox = TestDir();
  std::atomic<bool> answer{false};
  Responder daemon(domain_, [&](const core::DemonstrationBatch&, int) {
    if (!answer) return std::optional<Answer>();
    return std::optional<Answer>(Answer{attractor_msg_BATCH_STATUS_ACCEPTED, "", 0});
  });
  BatchPublisherOptions options = PublisherOptions();
  options.outbox_dir = outbox;
  BatchPublisher publisher(participant_, options);
  const AckResult late = publisher.Submit("reach", SmallDemos(12), 100ms);
  ASSERT_EQ(late.status, AckStatus::kTimeout);
  ASSERT_EQ(OutboxFiles(outbox).size(), 1u);
  ASSERT_TRUE(daemon.WaitForCopies(1));

  // The daemon answers the old batch late, then a new batch is submitted and accepted: the
  // publisher takes the late ack on the way and drops the old batch from the outbox too.
  daemon.Send(daemon.received().front(), {attractor_msg_BATCH_STATUS_ACCEPTED, "", 0});
  answer = true;
  const AckResult next = publisher.Submit("reach", SmallDemos(13), kTimeout);
  EXPECT_EQ(next.status, AckStatus::kAccepted);
  EXPECT_TRUE(OutboxFiles(outbox).empty());
}

TEST_F(ClientTest, SubmitRejectsBadInputNamingIt) {
  BatchPublisher publisher(participant_, PublisherOptions());
  EXPECT_EQ(InvalidArgumentOf([&] { publisher.Submit("a b", SmallDemos(14), 1ms); }),
            "skill = \"a b\": must use only the characters [A-Za-z0-9_.-]");
  EXPECT_EQ(InvalidArgumentOf([&] { publisher.Submit("reach", core::Demonstrations(), 1ms); }),
            "Submit: the batch of skill reach has no demonstrations: must have >= 1");
  EXPECT_EQ(InvalidArgumentOf([&] {
              publisher.Submit("reach", SmallDemos(14), 1ms, core::BatchId{"other", 77, 1});
            }),
            "Submit: id.robot = \"other\": must equal BatchPublisherOptions.robot = \"robot-1\"");
  EXPECT_EQ(publisher.next_sequence(), 1u);  // nothing was used up
  BatchPublisherOptions bad = PublisherOptions();
  bad.resend_interval = 0ms;
  EXPECT_THAT(InvalidArgumentOf([&] { BatchPublisher p(participant_, bad); }),
              HasSubstr("resend_interval = 0 ms"));
}

}  // namespace
}  // namespace attractor::client
