// Retention (Store::ApplyRetention) on the SQLite file and on a real PostgreSQL server: what is
// never removed (active, pinned, tagged, annotated, candidates, branch tips, queued and held
// batches, what a protected version learned), lineage handed on through removed versions, the
// hourly and daily thinning, the batch reservoir over time, dry runs, the space given back, and
// kill -9 in the middle of a removal.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/server/store.hpp"
#include "postgres_server.hpp"
#include "sqlite_pragma.hpp"

namespace attractor::server {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr std::int64_t kHour = 3'600'000;
constexpr std::int64_t kDay = 24 * kHour;
// A fixed clock: 2026-12-01T00:00:00Z.
constexpr std::int64_t kNow = 1'796'083'200'000;

// Keeps only what the test names (nothing by count or age beyond one newest of each).
RetentionPolicy Tight() {
  RetentionPolicy p;
  p.keep_versions = 1;
  p.hourly_hours = 0;
  p.daily_days = 0;
  p.keep_batches = 1;
  p.min_batch_age_s = 0;
  p.reservoir_batches = 0;
  return p;
}

std::string MessageOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const core::Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an exception";
  return "";
}

class RetentionTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = info->name();
    std::replace(name.begin(), name.end(), '/', '_');
    dir_ = fs::temp_directory_path() / "attractor_retention" / std::to_string(::getpid()) / name;
    fs::remove_all(dir_);
    path_ = dir_ / "store.db";
    if (GetParam() != "postgresql") return;
    testing::PostgresServer& server = testing::PostgresServer::Get();
    if (!server.available()) {
      if (testing::PostgresServer::required()) FAIL() << server.why();
      GTEST_SKIP() << server.why();
    }
    uri_ = server.NewDatabase(name.substr(0, name.find('_')));
  }
  void TearDown() override {
    if (!uri_.empty()) testing::PostgresServer::Get().DropDatabases();
    fs::remove_all(dir_);
  }
  Store OpenStore() const { return uri_.empty() ? Store::Open(path_) : Store::Connect(uri_); }

  // A batch received at `at`, of `bytes` bytes.
  static std::int64_t Batch(Store& store, std::int64_t seq, std::int64_t at,
                            std::size_t bytes = 16) {
    NewBatch b;
    static const std::string kSkill = "s";
    static const std::string kRobot = "r";
    b.skill = kSkill;
    b.key.robot = kRobot;
    b.key.sequence = seq;
    // Bytes that do not compress (PostgreSQL compresses what does).
    b.payload = std::string(bytes, 'a');
    std::uint64_t x = 0x9E3779B97F4A7C15ULL * static_cast<std::uint64_t>(seq + 1);
    for (char& c : b.payload) {
      x = (x * 6364136223846793005ULL) + 1442695040888963407ULL;
      c = static_cast<char>(x >> 56);
    }
    b.received_at_ms = at;
    return store.InsertBatches(std::span<const NewBatch>(&b, 1)).front().batch_id;
  }
  // An update of `parent` that learned `batch`, created at `at`.
  static std::int64_t Update(Store& store, std::optional<std::int64_t> parent, std::int64_t batch,
                             std::int64_t at) {
    NewModelVersion v;
    v.parent_version = parent;
    v.k = 3;
    v.stable = true;
    v.payload = "model";
    v.learner_state = "state";
    v.learned_batches = {batch};
    v.created_at_ms = at;
    return store.AddModelVersion("s", v).info.version;
  }
  // A chain of `n` updates, one batch each, a minute apart from kNow - n minutes; returns the
  // batch ids (version i + 1 learned batch i).
  static std::vector<std::int64_t> Chain(Store& store, int n) {
    std::vector<std::int64_t> batches;
    std::optional<std::int64_t> parent;
    for (int i = 0; i < n; ++i) {
      const std::int64_t at = kNow - ((n - i) * 60'000);
      batches.push_back(Batch(store, i, at));
      parent = Update(store, parent, batches.back(), at);
    }
    return batches;
  }
  static std::vector<std::int64_t> Versions(const Store& store) {
    std::vector<std::int64_t> out;
    for (const ModelVersionInfo& v : store.ListVersions("s")) out.push_back(v.version);
    return out;
  }
  static std::vector<std::int64_t> BatchIds(const Store& store) {
    std::vector<std::int64_t> out;
    for (const BatchRecord& b : store.BatchSummaries("s")) out.push_back(b.id);
    return out;
  }

  fs::path dir_;
  fs::path path_;
  std::string uri_;
};

INSTANTIATE_TEST_SUITE_P(Backends, RetentionTest, ::testing::Values("sqlite", "postgresql"),
                         [](const ::testing::TestParamInfo<std::string>& p) { return p.param; });

TEST_P(RetentionTest, WhatIsActivePinnedTaggedAnnotatedOrACandidateIsNeverRemoved) {
  Store store = OpenStore();
  const std::vector<std::int64_t> batches = Chain(store, 20);
  store.SetActive("s", 5);  // pinned
  ASSERT_TRUE(store.TagVersion("s", 9, "good"));
  store.SetVersionNote("s", 12, "the one from the demo day");
  // A candidate at the end (learning waits for it), with its held batch.
  const std::int64_t held = Batch(store, 100, kNow);
  NewModelVersion candidate;
  candidate.parent_version = 20;
  candidate.k = 3;
  candidate.stable = true;
  candidate.payload = "candidate";
  candidate.learned_batches = {held};
  candidate.candidate = true;
  candidate.review_reason = "unlike the rest";
  ASSERT_EQ(store.AddModelVersion("s", candidate).activation, Activation::kHeld);
  const std::int64_t queued = Batch(store, 101, kNow);

  const RetentionReport report = store.ApplyRetention("s", Tight(), false, kNow + kDay);
  EXPECT_FALSE(report.dry_run);
  // Kept: 5 (active, pinned), 9 (tagged), 12 (noted), 21 (the candidate, and the newest).
  EXPECT_EQ(Versions(store), (std::vector<std::int64_t>{5, 9, 12, 21}));
  EXPECT_EQ(report.versions_kept, 4);
  EXPECT_EQ(static_cast<std::int64_t>(report.versions_removed.size()), 17);
  EXPECT_EQ(store.ActiveVersion("s"), 5);
  EXPECT_TRUE(store.GetSkill("s")->pinned);
  EXPECT_EQ(store.PendingCandidate("s"), 21);
  EXPECT_EQ(store.ListVersions("s")[1].tags, (std::vector<std::string>{"good"}));
  EXPECT_EQ(store.ListVersions("s")[2].note, "the one from the demo day");
  EXPECT_TRUE(store.GetLearnerState("s", 5).has_value());
  // Batches kept: the held one and the queued one (also the newest); the learned ones go.
  EXPECT_EQ(BatchIds(store), (std::vector<std::int64_t>{held, queued}));
  EXPECT_EQ(report.batches_removed, 20);
  EXPECT_EQ(store.PendingBatches("s").size(), 1u);
  EXPECT_EQ(store.BatchSummaries("s")[0].review, BatchReview::kHeld);
  // Parents point at the nearest kept ancestor; the lineage is what it was, less what went,
  // which it counts: 21 inherited 13..20's batches (8), and 12, 9 and 5 count their own and
  // what they inherited (3, 4 and 5).
  const std::vector<ModelVersionInfo> versions = store.ListVersions("s");
  EXPECT_EQ(versions[0].parent_version, std::nullopt);
  EXPECT_EQ(versions[1].parent_version, 5);
  EXPECT_EQ(versions[2].parent_version, 9);
  EXPECT_EQ(versions[3].parent_version, 12);
  EXPECT_EQ(store.Lineage("s", 21), (std::vector<std::int64_t>{held}));
  EXPECT_EQ(store.LineageThinned("s", 21), 20);
  EXPECT_EQ(store.LineageThinned("s", 9), 9);
  EXPECT_EQ(store.LineageThinned("s", 5), 5);
  const StoreCounts counts = store.Counts("s");
  EXPECT_EQ(counts.versions_thinned, 17);
  EXPECT_EQ(counts.batches_thinned, 20);
  EXPECT_EQ(store.Counts().versions_thinned, 17);
  // Nothing more to remove: a second run is a no-op.
  const RetentionReport again = store.ApplyRetention("s", Tight(), false, kNow + kDay);
  EXPECT_TRUE(again.versions_removed.empty());
  EXPECT_EQ(again.batches_removed, 0);
  // The store still learns: the next version number follows the newest.
  store.ApproveVersion("s", 21);
  EXPECT_EQ(Update(store, 21, queued, kNow + kDay), 22);
}

TEST_P(RetentionTest, LineageIsHandedOnThroughRemovedVersionsAndCountsRemovedBatches) {
  Store store = OpenStore();
  const std::vector<std::int64_t> batches = Chain(store, 10);
  // A consolidation (learned from scratch) after 10, then two updates of it.
  NewModelVersion consolidation;
  consolidation.parent_version = 10;
  consolidation.k = 4;
  consolidation.stable = true;
  consolidation.payload = "consolidated";
  consolidation.lineage = batches;
  consolidation.created_at_ms = kNow;
  ASSERT_EQ(store.AddModelVersion("s", consolidation).info.version, 11);
  const std::int64_t b11 = Batch(store, 11, kNow);
  Update(store, 11, b11, kNow);
  const std::int64_t b12 = Batch(store, 12, kNow);
  Update(store, 12, b12, kNow);
  std::vector<std::int64_t> all = batches;
  all.push_back(b11);
  all.push_back(b12);
  ASSERT_EQ(store.Lineage("s", 13), all);
  ASSERT_EQ(store.Lineage("s", 10), batches);

  // Versions only: keep 3 and 10 (tagged); batches all kept.
  RetentionPolicy versions_only = Tight();
  versions_only.keep_batches = 1000;
  store.TagVersion("s", 3, "old");
  store.TagVersion("s", 10, "before the consolidation");
  store.ApplyRetention("s", versions_only, false, kNow + kDay);
  EXPECT_EQ(Versions(store), (std::vector<std::int64_t>{3, 10, 13}));
  EXPECT_EQ(store.Lineage("s", 13), all) << "through the removed consolidation and update";
  EXPECT_EQ(store.Lineage("s", 10), batches) << "4..9 handed their batches to 10";
  EXPECT_EQ(store.Lineage("s", 3), (std::vector<std::int64_t>{batches[0], batches[1], batches[2]}));
  EXPECT_EQ(store.ListVersions("s")[2].parent_version, 10);
  // The batches learned by removed versions belong to the kept version that inherited them.
  for (const BatchRecord& b : store.BatchSummaries("s")) {
    ASSERT_TRUE(b.model_version.has_value()) << b.id;
    EXPECT_THAT(*b.model_version, ::testing::AnyOf(3, 10, 13)) << b.id;
    EXPECT_EQ(b.status, BatchStatus::kLearned);
  }
  EXPECT_EQ(store.LineageThinned("s", 13), 0);

  // Then batches: keep the newest 2. The lineages lose the others and count them.
  RetentionPolicy batches_too = Tight();
  batches_too.keep_batches = 2;
  const RetentionReport report = store.ApplyRetention("s", batches_too, false, kNow + kDay);
  EXPECT_EQ(report.batches_removed, 10);
  EXPECT_EQ(BatchIds(store), (std::vector<std::int64_t>{b11, b12}));
  EXPECT_EQ(store.Lineage("s", 13), (std::vector<std::int64_t>{b11, b12}));
  EXPECT_EQ(store.LineageThinned("s", 13), 10);
  EXPECT_TRUE(store.Lineage("s", 10).empty());
  EXPECT_EQ(store.LineageThinned("s", 10), 10);
  EXPECT_EQ(store.LineageThinned("s", 3), 3);
}

TEST_P(RetentionTest, VersionsAreThinnedToOnePerHourAndOnePerDay) {
  Store store = OpenStore();
  // Four versions an hour for four days before kNow.
  std::optional<std::int64_t> parent;
  std::vector<std::int64_t> created;
  for (std::int64_t t = kNow - (4 * kDay); t < kNow; t += kHour / 4) {
    const std::int64_t b = Batch(store, static_cast<std::int64_t>(created.size()), t);
    parent = Update(store, parent, b, t);
    created.push_back(t);
  }
  RetentionPolicy policy = Tight();
  policy.keep_versions = 8;
  policy.hourly_hours = 24;
  policy.daily_days = 3;
  const RetentionReport dry = store.ApplyRetention("s", policy, true, kNow);
  EXPECT_TRUE(dry.dry_run);
  EXPECT_EQ(static_cast<std::int64_t>(Versions(store).size()),
            static_cast<std::int64_t>(created.size()))
      << "a dry run changes nothing";
  const RetentionReport report = store.ApplyRetention("s", policy, false, kNow);
  EXPECT_EQ(report.versions_removed, dry.versions_removed) << "the dry run said what would go";
  EXPECT_EQ(report.batches_removed, dry.batches_removed);
  EXPECT_EQ(report.bytes_removed, dry.bytes_removed);
  EXPECT_GT(report.bytes_removed, 0);

  std::set<std::int64_t> hours;
  std::set<std::int64_t> days;
  int newest = 0;
  for (const ModelVersionInfo& v : store.ListVersions("s")) {
    const std::int64_t age = kNow - v.created_at_ms;
    if (age <= 2 * kHour) ++newest;
    if (age <= kDay) {
      EXPECT_TRUE(hours.insert(v.created_at_ms / kHour).second || age <= 2 * kHour)
          << "two versions of one hour beyond the newest 8: v" << v.version;
    } else {
      EXPECT_LE(age, 3 * kDay) << "v" << v.version << " older than the daily window";
      EXPECT_TRUE(days.insert(v.created_at_ms / kDay).second) << "v" << v.version;
    }
  }
  EXPECT_EQ(newest, 8) << "the newest 8 (two hours at four an hour)";
  EXPECT_EQ(hours.size(), 24u) << "one per hour of the last day";
  EXPECT_EQ(days.size(), 2u) << "one per day of the two days before (the day window is 3)";
}

TEST_P(RetentionTest, OldBatchesAreThinnedToAReservoirSpreadOverTheHistory) {
  Store store = OpenStore();
  // 500 learned batches, one a minute, then two queued and an excluded one.
  const std::vector<std::int64_t> learned = Chain(store, 500);
  const std::int64_t excluded = learned[100];
  store.ExcludeBatches("s", std::span<const std::int64_t>(&excluded, 1), "wrong units");
  RetentionPolicy policy;  // the default version rules
  policy.keep_batches = 50;
  policy.min_batch_age_s = 3600;  // the last hour's 60
  policy.reservoir_batches = 40;
  const RetentionReport report = store.ApplyRetention("s", policy, false, kNow);
  const std::vector<BatchRecord> left = store.BatchSummaries("s");
  EXPECT_EQ(static_cast<std::int64_t>(left.size()), report.batches_kept);
  // 60 young (the newest 50 are among them), the versions' own batches of the versions kept by
  // age (the newest 100 versions, hourly, daily) are not protected, and 40 of the 440 older.
  std::int64_t young = 0;
  std::vector<std::int64_t> old_times;
  for (const BatchRecord& b : left) {
    EXPECT_NE(b.id, excluded) << "an excluded batch is not in the reservoir";
    if (b.received_at_ms >= kNow - kHour) {
      ++young;
    } else {
      old_times.push_back(b.received_at_ms);
    }
  }
  EXPECT_EQ(young, 60);
  ASSERT_EQ(old_times.size(), 40u);
  // Spread in time: no gap between kept old batches longer than twice the even spacing.
  const std::int64_t span = (kNow - kHour) - (kNow - (500 * 60'000));
  for (std::size_t i = 1; i < old_times.size(); ++i) {
    EXPECT_LE(old_times[i] - old_times[i - 1], 2 * span / 40) << i;
  }
  EXPECT_LE(old_times.front() - (kNow - (500 * 60'000)), span / 40) << "the oldest era kept";
  // Retention never removes a batch still to learn.
  const std::int64_t q = Batch(store, 1000, kNow - (10 * kDay));
  store.ApplyRetention("s", Tight(), false, kNow);
  ASSERT_EQ(store.PendingBatches("s").size(), 1u);
  EXPECT_EQ(store.PendingBatches("s")[0].id, q);
}

TEST_P(RetentionTest, BranchTipsStayAndFailedVersionsGoWithoutTheirBatches) {
  Store store = OpenStore();
  const std::vector<std::int64_t> batches = Chain(store, 4);  // 1..4
  store.Rollback("s");                                        // active 3, pinned
  const std::int64_t b = Batch(store, 10, kNow);
  Update(store, 3, b, kNow);  // 5, child of 3: 4 is the tip of a branch
  const std::int64_t bad = Batch(store, 11, kNow);
  NewModelVersion failed;
  failed.parent_version = 5;
  failed.status = VersionStatus::kFailed;
  failed.failure_reason = "unstable";
  failed.k = 2;
  failed.payload = "bad";
  failed.learned_batches = {bad};
  failed.created_at_ms = kNow;
  store.AddModelVersion("s", failed);  // 6
  const std::int64_t last = Batch(store, 12, kNow);
  Update(store, 5, last, kNow);  // 7
  store.Unpin("s");
  RetentionPolicy policy = Tight();
  policy.keep_batches = 100;
  store.ApplyRetention("s", policy, false, kNow + kDay);
  // 4: a branch tip (no kept descendant) stays; 6 (failed) goes, its batch stays failed.
  EXPECT_EQ(Versions(store), (std::vector<std::int64_t>{4, 7}));
  EXPECT_EQ(store.Lineage("s", 4), (std::vector<std::int64_t>(batches.begin(), batches.end())));
  EXPECT_EQ(store.Lineage("s", 7),
            (std::vector<std::int64_t>{batches[0], batches[1], batches[2], b, last}));
  const std::optional<BatchRecord> failed_batch = store.GetBatch("s", bad);
  ASSERT_TRUE(failed_batch.has_value());
  EXPECT_EQ(failed_batch->status, BatchStatus::kFailed);
  EXPECT_EQ(failed_batch->error, "unstable");
  EXPECT_FALSE(failed_batch->model_version.has_value()) << "its version was removed";
}

// Runs bounded by max_rows (the daemon's, so that a batch's insert never waits long): each
// removes at most that many rows, the oldest versions first, says when more are due, and together
// they end where one run ends.
TEST_P(RetentionTest, BoundedRunsEndWhereOneRunEnds) {
  Store store = OpenStore();
  Chain(store, 120);
  store.TagVersion("s", 30, "kept");
  RetentionPolicy policy = Tight();
  policy.keep_versions = 10;
  policy.keep_batches = 15;
  const RetentionReport whole = store.ApplyRetention("s", policy, true, kNow + kDay);
  ASSERT_EQ(whole.versions_removed.size(), 109u);
  ASSERT_EQ(whole.batches_removed, 105);
  std::vector<std::int64_t> removed;
  std::int64_t batches = 0;
  int runs = 0;
  for (;;) {
    const RetentionReport run = store.ApplyRetention("s", policy, false, kNow + kDay, 40);
    ++runs;
    const auto rows = static_cast<std::int64_t>(run.versions_removed.size()) + run.batches_removed;
    EXPECT_LE(rows, 40) << "run " << runs;
    if (!removed.empty() && !run.versions_removed.empty()) {
      EXPECT_GT(run.versions_removed.front(), removed.back()) << "the oldest versions first";
    }
    removed.insert(removed.end(), run.versions_removed.begin(), run.versions_removed.end());
    batches += run.batches_removed;
    if (!run.more) break;
    ASSERT_LT(runs, 20) << "runs that never end";
  }
  EXPECT_EQ(runs, 6) << "214 rows in runs of 40";
  EXPECT_EQ(removed, whole.versions_removed);
  EXPECT_EQ(batches, whole.batches_removed);
  EXPECT_EQ(
      store.Lineage("s", 120).size() + static_cast<std::size_t>(store.LineageThinned("s", 120)),
      120u);
  EXPECT_TRUE(store.GetVersion("s", 30).has_value());
  EXPECT_THAT(MessageOf([&] { store.ApplyRetention("s", policy, false, kNow, -1); }),
              HasSubstr("max_rows = -1: must be >= 0"));
}

TEST_P(RetentionTest, InvalidPoliciesAndUnknownSkillsAreRejected) {
  Store store = OpenStore();
  Chain(store, 2);
  RetentionPolicy p;
  p.keep_versions = 0;
  EXPECT_THAT(MessageOf([&] { store.ApplyRetention("s", p, true); }),
              HasSubstr("RetentionPolicy.keep_versions = 0: must be >= 1"));
  p = {};
  p.reservoir_batches = -1;
  EXPECT_THAT(MessageOf([&] { store.ApplyRetention("s", p, false); }),
              HasSubstr("RetentionPolicy.reservoir_batches = -1: must be >= 0"));
  p = {};
  p.min_batch_age_s = -5;
  EXPECT_THAT(MessageOf([&] { store.ApplyRetention("s", p, false); }),
              HasSubstr("RetentionPolicy.min_batch_age_s = -5: must be >= 0"));
  EXPECT_THAT(MessageOf([&] { store.ApplyRetention("nope", {}, true); }), HasSubstr("nope"));
  EXPECT_THAT(MessageOf([&] { store.LineageThinned("s", 99); }),
              HasSubstr("version = 99: skill 's' has no such version"));
  EXPECT_EQ(Versions(store), (std::vector<std::int64_t>{1, 2})) << "nothing changed";
}

TEST_P(RetentionTest, RemovedSpaceIsGivenBack) {
  {
    Store store = OpenStore();
    std::optional<std::int64_t> parent;
    for (int i = 0; i < 200; ++i) {
      const std::int64_t b = Batch(store, i, kNow - kDay, std::size_t{64} * 1024);
      parent = Update(store, parent, b, kNow - kDay);
    }
    const std::int64_t before = store.SizeBytes();
    EXPECT_GT(before, 200 * 64 * 1024);
    const RetentionReport report = store.ApplyRetention("s", Tight(), false, kNow);
    EXPECT_EQ(report.batches_removed, 199);
    EXPECT_GE(report.bytes_removed, 199 * 64 * 1024);
    store.ReturnSpace();
    if (uri_.empty()) {
      EXPECT_LT(store.SizeBytes(), before / 10) << "SQLite's file pages after the vacuum";
    }
  }
  if (uri_.empty()) {
    EXPECT_EQ(testing::SqlitePragma(path_, "auto_vacuum"), 2)
        << "a new store uses incremental vacuum";
    EXPECT_LT(fs::file_size(path_), 2u * 1024 * 1024) << "the file itself shrank";
  }
}

// kill -9 while a big removal runs: the store opens (integrity check), and it is as before or as
// after, never between: what the policy keeps is all there either way.
TEST_P(RetentionTest, Kill9DuringRetentionLosesNothingThePolicyKeeps) {
  RetentionPolicy policy = Tight();
  policy.keep_versions = 5;
  policy.keep_batches = 5;
  policy.reservoir_batches = 50;
  std::vector<std::int64_t> before_versions;
  std::vector<std::int64_t> before_batches;
  RetentionReport plan;
  {
    Store store = OpenStore();
    std::optional<std::int64_t> parent;
    for (int i = 0; i < 1500; ++i) {
      const std::int64_t b = Batch(store, i, kNow - kDay + (i * 1000), std::size_t{4096});
      parent = Update(store, parent, b, kNow - kDay + (i * 1000));
    }
    store.TagVersion("s", 1234, "keep");
    before_versions = Versions(store);
    before_batches = BatchIds(store);
    plan = store.ApplyRetention("s", policy, true, kNow);
    ASSERT_GT(plan.versions_removed.size(), 1400u);
  }
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(pipe_fds[0]);
    try {
      Store store = OpenStore();
      const char started = 'S';
      if (::write(pipe_fds[1], &started, 1) != 1) ::_exit(2);
      store.ApplyRetention("s", policy, false, kNow);
    } catch (...) {
      ::_exit(3);
    }
    ::_exit(0);
  }
  ::close(pipe_fds[1]);
  char byte = 0;
  ASSERT_EQ(::read(pipe_fds[0], &byte, 1), 1) << "child died before the removal";
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ::close(pipe_fds[0]);

  Store store = OpenStore();  // the integrity check included
  const std::vector<std::int64_t> versions = Versions(store);
  const std::set<std::int64_t> removed(plan.versions_removed.begin(), plan.versions_removed.end());
  std::vector<std::int64_t> after;
  for (const std::int64_t v : before_versions) {
    if (!removed.contains(v)) after.push_back(v);
  }
  EXPECT_TRUE(versions == before_versions || versions == after)
      << "as before or as after: " << versions.size() << " versions";
  EXPECT_TRUE(BatchIds(store).size() == before_batches.size() ||
              static_cast<std::int64_t>(BatchIds(store).size()) == plan.batches_kept);
  for (const std::int64_t v : after) {
    EXPECT_TRUE(store.GetVersion("s", v).has_value()) << v;
    EXPECT_TRUE(store.GetLearnerState("s", v).has_value()) << v;
  }
  EXPECT_EQ(store.ActiveVersion("s"), before_versions.back());
  EXPECT_EQ(store.ListVersions("s").back().version, 1500);
  EXPECT_TRUE(store.GetVersion("s", 1234).has_value()) << "tagged";
  // Whichever it was, a run now finishes the job and leaves what the policy keeps.
  store.ApplyRetention("s", policy, false, kNow);
  EXPECT_EQ(Versions(store), after);
  EXPECT_EQ(
      static_cast<std::int64_t>(store.Lineage("s", 1500).size()) + store.LineageThinned("s", 1500),
      1500);
}

}  // namespace
}  // namespace attractor::server
