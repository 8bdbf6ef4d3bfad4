// The daemon's store (the SQLite file, and the same guarantees on PostgreSQL): idempotent batches,
// versions and the active alias, durability across reopen and kill -9, cascading delete,
// concurrency, and rejection of foreign files.

#include "attractor/server/store.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "attractor/model/error.hpp"
#include "postgres_internal.hpp"
#include "postgres_server.hpp"
#include "small_fs.hpp"
#include "sqlite_pragma.hpp"

namespace attractor::server {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

// The message of the exception of type E that `f` throws; fails the test if it throws nothing.
template <typename E>
std::string ThrownMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an exception";
  return "";
}

NewModelVersion OkVersion(std::optional<std::int64_t> parent, const std::string& payload) {
  NewModelVersion v;
  v.parent_version = parent;
  v.k = 3;
  v.stable = true;
  v.payload = payload;
  return v;
}

NewModelVersion FailedVersion(std::optional<std::int64_t> parent, const std::string& reason) {
  NewModelVersion v;
  v.parent_version = parent;
  v.status = VersionStatus::kFailed;
  v.failure_reason = reason;
  v.k = 2;
  v.payload = "bad model";
  return v;
}

// Overwrites `size` bytes at `offset` of a file.
void Patch(const fs::path& file, std::streamoff offset, const std::string& bytes) {
  std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
  ASSERT_TRUE(f.is_open()) << file;
  f.seekp(offset);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(f.good());
}

std::string BigEndian32(std::uint32_t v) {
  return {static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8),
          static_cast<char>(v)};
}

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("attractor_store_test_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    path_ = dir_ / "nested" / "folder" / "store.db";
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
  fs::path path_;
};

// The tests of what every backend guarantees, run on the embedded SQLite file and on a real
// PostgreSQL server (tests/support/postgres_server.hpp): a fresh store each.
class StoreBackendTest : public StoreTest, public ::testing::WithParamInterface<std::string> {
 protected:
  void SetUp() override {
    StoreTest::SetUp();
    if (GetParam() != "postgresql") return;
    testing::PostgresServer& server = testing::PostgresServer::Get();
    if (!server.available()) {
      if (testing::PostgresServer::required()) FAIL() << server.why();
      GTEST_SKIP() << server.why();
    }
    uri_ = server.NewDatabase(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override {
    if (!uri_.empty()) testing::PostgresServer::Get().DropDatabases();
    StoreTest::TearDown();
  }

  Store OpenStore() const { return uri_.empty() ? Store::Open(path_) : Store::Connect(uri_); }
  // Another store of the same backend.
  Store OpenOther() const {
    if (uri_.empty()) return Store::Open(path_.parent_path() / "other.db");
    return Store::Connect(testing::PostgresServer::Get().NewDatabase("other"));
  }

  std::string uri_;  // empty for SQLite
};

INSTANTIATE_TEST_SUITE_P(Backends, StoreBackendTest, ::testing::Values("sqlite", "postgresql"),
                         [](const ::testing::TestParamInfo<std::string>& p) { return p.param; });

// Supervision: a candidate is stored but never active (its batches held) until approved;
// rejected, it never is and its batches are excluded; excluded batches are left out of refits
// and never learned; a version's lineage is its batches and its parent's (a refit's its own).
TEST_P(StoreBackendTest, CandidatesWaitForApprovalAndRejectionExcludesTheirBatches) {
  Store store = OpenStore();
  const std::int64_t b1 = store.InsertBatch("s", {"r", 0, 1}, "one").batch_id;
  NewModelVersion first = OkVersion(std::nullopt, "m1");
  first.learned_batches = {b1};
  ASSERT_EQ(store.AddModelVersion("s", first).activation, Activation::kActivated);
  const std::int64_t b2 = store.InsertBatch("s", {"r", 0, 2}, "two").batch_id;
  NewModelVersion held = OkVersion(1, "m2");
  held.learned_batches = {b2};
  held.candidate = true;
  held.review_reason = "looks like another motion";
  held.resemblance = R"({"e_dot":0.9})";
  const AddVersionResult added = store.AddModelVersion("s", held);
  EXPECT_EQ(added.activation, Activation::kHeld);
  EXPECT_EQ(added.info.review, VersionReview::kPending);
  EXPECT_EQ(store.ActiveVersion("s"), 1);
  EXPECT_EQ(store.PendingCandidate("s"), 2);
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.SetActive("s", 2); }),
              HasSubstr("is a candidate awaiting review: approve it"));
  EXPECT_EQ(store.Unpin("s"), 1) << "an unpin does not reach a candidate";
  std::vector<BatchRecord> listed = store.BatchSummaries("s");
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_EQ(listed[1].review, BatchReview::kHeld);
  EXPECT_EQ(listed[1].review_reason, "looks like another motion");
  EXPECT_EQ(listed[1].resemblance, R"({"e_dot":0.9})");
  EXPECT_TRUE(listed[1].payload.empty()) << "summaries carry no payload";
  EXPECT_EQ(store.Counts("s").batches_held, 1);
  EXPECT_EQ(store.Lineage("s", 2), (std::vector<std::int64_t>{b1, b2}));

  EXPECT_EQ(store.ApproveVersion("s", 2), Activation::kActivated);
  EXPECT_EQ(store.ActiveVersion("s"), 2);
  EXPECT_FALSE(store.PendingCandidate("s").has_value());
  EXPECT_EQ(store.BatchSummaries("s")[1].review, BatchReview::kNone);
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.ApproveVersion("s", 2); }),
              HasSubstr("is not a candidate awaiting review (it was approved)"));

  const std::int64_t b3 = store.InsertBatch("s", {"r", 0, 3}, "three").batch_id;
  NewModelVersion bad = OkVersion(2, "m3");
  bad.learned_batches = {b3};
  bad.candidate = true;
  bad.review_reason = "in other units";
  store.AddModelVersion("s", bad);
  store.RejectVersion("s", 3, "rejected by op1");
  EXPECT_EQ(store.ActiveVersion("s"), 2);
  EXPECT_EQ(store.ListVersions("s")[2].review, VersionReview::kRejected);
  EXPECT_EQ(store.BatchSummaries("s")[2].review, BatchReview::kExcluded);
  EXPECT_EQ(store.Counts("s").batches_excluded, 1);
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.SetActive("s", 3); }),
              HasSubstr("was rejected"));

  // Exclude and include: a refit's batches are those not excluded; a queued excluded batch is
  // never pending.
  const std::int64_t b4 = store.InsertBatch("s", {"r", 0, 4}, "four").batch_id;
  const std::int64_t exclude[] = {b1, b4};
  EXPECT_EQ(store.ExcludeBatches("s", exclude, "wrong units"), (std::vector<std::int64_t>{b1, b4}));
  EXPECT_TRUE(store.PendingBatches("s").empty());
  std::vector<std::int64_t> refit;
  for (const BatchRecord& b : store.RefitBatches("s")) refit.push_back(b.id);
  EXPECT_EQ(refit, (std::vector<std::int64_t>{b2}));
  NewModelVersion again = OkVersion(2, "m5");
  again.lineage = refit;
  store.AddModelVersion("s", again);
  EXPECT_EQ(store.Lineage("s", 4), (std::vector<std::int64_t>{b2})) << "a refit's own";
  const std::int64_t include[] = {b4, 999};
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.IncludeBatches("s", include); }),
              HasSubstr("batch 999: skill 's' has no such batch"));
  EXPECT_EQ(store.BatchSummaries("s")[3].review, BatchReview::kExcluded) << "nothing changed";
  const std::int64_t include_b4[] = {b4};
  EXPECT_EQ(store.IncludeBatches("s", include_b4), (std::vector<std::int64_t>{b4}));
  ASSERT_EQ(store.PendingBatches("s").size(), 1u);
  EXPECT_EQ(store.PendingBatches("s")[0].id, b4);
  EXPECT_EQ(store.BatchSummaries("s")[3].review_reason, "");
}

TEST_P(StoreBackendTest, InsertBatchesCommitsAGroupAtOnce) {
  Store store = OpenStore();
  store.InsertBatch("s", {"r", 1, 1}, "one");
  const auto row = [](const char* skill, std::int64_t sequence, const char* payload) {
    NewBatch b;
    b.skill = skill;
    b.key = BatchKey{"r", 1, sequence};
    b.payload = payload;
    return b;
  };
  const std::vector<NewBatch> group = {row("s", 2, "two"), row("t", 1, "t-one"),
                                       row("s", 2, "two"),    // again in the group
                                       row("s", 1, "other"),  // other content
                                       row("s", 3, "three")};
  const std::vector<InsertBatchResult> r = store.InsertBatches(group);
  ASSERT_EQ(r.size(), 5u);
  EXPECT_EQ(r[0].outcome, InsertOutcome::kInserted);
  EXPECT_EQ(r[1].outcome, InsertOutcome::kInserted);
  EXPECT_EQ(r[2].outcome, InsertOutcome::kDuplicate);
  EXPECT_EQ(r[2].batch_id, r[0].batch_id);
  EXPECT_EQ(r[3].outcome, InsertOutcome::kConflict);
  EXPECT_EQ(r[4].outcome, InsertOutcome::kInserted);
  EXPECT_EQ(store.PendingBatches("s").size(), 3u);
  EXPECT_EQ(store.PendingBatches("t").size(), 1u);
  // A group with an invalid member stores nothing.
  std::vector<NewBatch> bad = {row("s", 9, "nine"), row("s", 10, "no robot")};
  bad[1].key.robot.clear();
  EXPECT_THROW(store.InsertBatches(bad), core::InvalidArgument);
  EXPECT_FALSE(store.FindBatch("s", {"r", 1, 9}).has_value());
  EXPECT_TRUE(store.InsertBatches({}).empty());
}

TEST_P(StoreBackendTest, PendingBatchesWithinLimitsReadsTheOldestOnly) {
  Store store = OpenStore();
  for (int i = 0; i < 5; ++i) {
    store.InsertBatch("s", {"r", 1, i}, std::string(100, static_cast<char>('a' + i)));
  }
  const auto ids = [](const std::vector<BatchRecord>& batches) {
    std::vector<std::int64_t> out;
    for (const BatchRecord& b : batches) out.push_back(b.key.sequence);
    return out;
  };
  EXPECT_EQ(ids(store.PendingBatches("s", 3, 1 << 20)), (std::vector<std::int64_t>{0, 1, 2}));
  EXPECT_EQ(ids(store.PendingBatches("s", 10, 250)), (std::vector<std::int64_t>{0, 1}));
  // The oldest is returned even when it alone is over the byte budget.
  EXPECT_EQ(ids(store.PendingBatches("s", 10, 1)), (std::vector<std::int64_t>{0}));
  EXPECT_EQ(store.PendingBatches("s", 1, 1 << 20)[0].payload, std::string(100, 'a'));
  EXPECT_EQ(store.PendingBatches("s", 10, 1 << 20).size(), 5u);
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.PendingBatches("s", 0, 1); }),
              HasSubstr("max_batches = 0: must be >= 1"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.PendingBatches("t", 1, 1); }),
              HasSubstr("t"));
}

// On a full filesystem every write fails with a transient StoreError, what was committed stays
// readable, and writes succeed again once there is space: nothing is lost or marked for good.
TEST_F(StoreTest, AFullDiskIsATransientErrorAndWritesResumeWhenThereIsSpace) {
  std::string why;
  const auto fs_small = testing::SmallFilesystem::Make(2 << 20, &why);
  if (!fs_small) GTEST_SKIP() << "cannot make a small filesystem: " << why;
  Store store = Store::Open(fs_small->dir() / "store.db");
  ASSERT_EQ(store.InsertBatch("s", {"r", 1, 1}, std::string(1000, 'a')).outcome,
            InsertOutcome::kInserted);
  ASSERT_GT(fs_small->Fill(), 0u);
  bool failed = false;
  int inserted = 0;
  // The first writes may still fit in pages SQLite has already allocated.
  for (int i = 2; i < 200 && !failed; ++i) {
    try {
      store.InsertBatch("s", {"r", 1, i}, std::string(64 * 1024, 'b'));
      ++inserted;
    } catch (const StoreError& e) {
      failed = true;
      EXPECT_TRUE(e.transient()) << e.what();
      EXPECT_TRUE(IsTransient(e));
      EXPECT_THAT(e.what(), ::testing::AnyOf(HasSubstr("full"), HasSubstr("I/O")));
    }
  }
  ASSERT_TRUE(failed) << inserted << " batches of 64 KiB fitted on a full 2 MiB filesystem";
  EXPECT_THROW(store.AddModelVersion("s", OkVersion(std::nullopt, std::string(256 * 1024, 'm'))),
               StoreError);
  // What was committed is intact.
  EXPECT_EQ(store.PendingBatches("s").size(), static_cast<std::size_t>(1 + inserted));
  EXPECT_EQ(store.PendingBatches("s").front().payload, std::string(1000, 'a'));
  EXPECT_FALSE(store.GetSkill("s")->latest_version.has_value());

  fs_small->Free();
  EXPECT_EQ(store.InsertBatch("s", {"r", 1, 1000}, std::string(64 * 1024, 'c')).outcome,
            InsertOutcome::kInserted);
  NewModelVersion v = OkVersion(std::nullopt, std::string(64 * 1024, 'm'));
  v.learned_batches = {store.PendingBatches("s").front().id};
  EXPECT_EQ(store.AddModelVersion("s", v).info.version, 1);
  EXPECT_EQ(store.Counts().batches_learned, 1);
}

TEST_F(StoreTest, AnEmptyFileIsRefusedAndANewStoreAppearsOnlyWhenComplete) {
  fs::create_directories(path_.parent_path());
  std::ofstream(path_).close();  // 0 bytes: what a lost or truncated store looks like
  const std::string message = ThrownMessage<StoreError>([&] { Store::Open(path_); });
  EXPECT_THAT(message, HasSubstr("is an empty file"));
  EXPECT_THAT(message, HasSubstr("remove the file to start an empty store"));
  EXPECT_EQ(fs::file_size(path_), 0u);  // untouched
  fs::remove(path_);
  // A leftover of a crash while creating the store does not matter.
  std::ofstream(path_.string() + ".new-" + std::to_string(::getpid())) << "half a store";
  {
    Store store = Store::Open(path_);
    store.InsertBatch("s", {"r", 1, 1}, "b");
  }
  EXPECT_GT(fs::file_size(path_), 0u);
  for (const auto& entry : fs::directory_iterator(path_.parent_path())) {
    EXPECT_EQ(entry.path().string().find(".new-"), std::string::npos) << entry.path();
  }
  EXPECT_EQ(Store::Open(path_).PendingBatches("s").size(), 1u);
}

TEST_F(StoreTest, AReadOnlyStoreIsRefusedAtOpen) {
  std::string why;
  const auto small = testing::SmallFilesystem::Make(4 << 20, &why);
  if (!small) GTEST_SKIP() << "cannot make a small filesystem: " << why;
  const fs::path path = small->dir() / "store.db";
  Store::Open(path).InsertBatch("s", {"r", 1, 1}, "b");
  ASSERT_TRUE(small->RemountReadOnly());
  const std::string message = ThrownMessage<StoreError>([&] { Store::Open(path); });
  EXPECT_THAT(message, HasSubstr("can only be read"));
}

TEST(StoreErrorTest, KindsOfErrors) {
  EXPECT_FALSE(StoreError("x").transient());
  EXPECT_TRUE(StoreError("x", StoreError::Kind::kTransient).transient());
  EXPECT_FALSE(IsTransient(core::InvalidArgument("x")));
  EXPECT_FALSE(IsTransient(StoreError("x")));
}

TEST_F(StoreTest, OpenCreatesFileAndFolders) {
  ASSERT_FALSE(fs::exists(path_.parent_path()));
  Store store = Store::Open(path_);
  EXPECT_TRUE(fs::exists(path_));
  EXPECT_EQ(store.path(), path_);
  const StoreCounts counts = store.Counts();
  EXPECT_EQ(counts.skills, 0);
  EXPECT_EQ(counts.batches_queued, 0);
  EXPECT_TRUE(store.ListSkills().empty());
}

TEST_P(StoreBackendTest, InvalidOptionsAndArgumentsAreRejected) {
  StoreOptions options;
  options.busy_timeout_ms = -1;
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { Store::Open(path_, options); }),
              HasSubstr("StoreOptions.busy_timeout_ms = -1: must be >= 0"));
  Store store = OpenStore();
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] {
                store.InsertBatch("", {"r", 0, 0}, "");
              }),
              HasSubstr("skill = '': must not be empty"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] {
                store.InsertBatch("s", {"", 0, 0}, "");
              }),
              HasSubstr("BatchKey.robot = '': must not be empty"));
  NewModelVersion v = OkVersion(std::nullopt, "m");
  v.k = -1;
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", v); }),
              HasSubstr("NewModelVersion.k = -1: must be >= 0"));
  v = FailedVersion(std::nullopt, "");
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", v); }),
              HasSubstr("NewModelVersion.failure_reason = '': must not be empty"));
  v = OkVersion(std::nullopt, "m");
  v.failure_reason = "why";
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", v); }),
              HasSubstr("must be empty when status is ok"));
  v = OkVersion(0, "m");
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", v); }),
              HasSubstr("NewModelVersion.parent_version = 0: must be >= 1"));
  v = OkVersion(std::nullopt, "m");
  v.learned_batches = {4, 4};
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", v); }),
              HasSubstr("batch 4 is listed twice"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.PendingBatches("nope"); }),
              HasSubstr("unknown skill 'nope'"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.ActiveVersion("nope"); }),
              HasSubstr("unknown skill 'nope'"));
  // Nothing was stored by the rejected calls.
  EXPECT_EQ(store.Counts().skills, 0);
}

TEST_P(StoreBackendTest, DuplicateBatchIsDetectedAndNotOverwritten) {
  Store store = OpenStore();
  const BatchKey key{"robot-1", 7, 42};
  const InsertBatchResult first = store.InsertBatch("reach", key, std::string("first\0x", 7));
  EXPECT_EQ(first.outcome, InsertOutcome::kInserted);
  EXPECT_EQ(first.status, BatchStatus::kQueued);
  const InsertBatchResult again = store.InsertBatch("reach", key, std::string("first\0x", 7));
  EXPECT_EQ(again.outcome, InsertOutcome::kDuplicate);
  EXPECT_EQ(again.batch_id, first.batch_id);
  // The same key with other content is a conflict, and the first content is kept.
  const InsertBatchResult other = store.InsertBatch("reach", key, "second payload");
  EXPECT_EQ(other.outcome, InsertOutcome::kConflict);
  EXPECT_EQ(other.batch_id, first.batch_id);
  EXPECT_EQ(other.status, BatchStatus::kQueued);
  EXPECT_EQ(store.InsertBatch("reach", key, std::string("first\0", 6)).outcome,
            InsertOutcome::kConflict);  // a prefix is other content

  const std::optional<BatchRecord> stored = store.FindBatch("reach", key);
  ASSERT_TRUE(stored.has_value());
  EXPECT_EQ(stored->payload, std::string("first\0x", 7));  // binary-safe, not overwritten
  EXPECT_EQ(stored->key.robot, "robot-1");
  EXPECT_EQ(stored->key.epoch, 7);
  EXPECT_EQ(stored->key.sequence, 42);
  EXPECT_EQ(store.Counts().batches_queued, 1);

  // Any field of the key, or the skill, makes a different batch.
  EXPECT_EQ(store.InsertBatch("reach", {"robot-1", 7, 43}, "").outcome, InsertOutcome::kInserted);
  EXPECT_EQ(store.InsertBatch("reach", {"robot-1", 8, 42}, "").outcome, InsertOutcome::kInserted);
  EXPECT_EQ(store.InsertBatch("reach", {"robot-2", 7, 42}, "").outcome, InsertOutcome::kInserted);
  EXPECT_EQ(store.InsertBatch("grasp", key, "").outcome, InsertOutcome::kInserted);
  EXPECT_EQ(store.Counts().batches_queued, 5);
  // An empty payload is stored as an empty value.
  EXPECT_EQ(store.FindBatch("grasp", key)->payload, "");

  // A duplicate of a learned batch reports what the first one became.
  const AddVersionResult v = store.AddModelVersion("reach", [&] {
    NewModelVersion n = OkVersion(std::nullopt, "m1");
    n.learned_batches = {first.batch_id};
    return n;
  }());
  const InsertBatchResult late = store.InsertBatch("reach", key, std::string("first\0x", 7));
  EXPECT_EQ(late.outcome, InsertOutcome::kDuplicate);
  EXPECT_EQ(late.status, BatchStatus::kLearned);
  EXPECT_EQ(late.model_version, v.info.version);
  const InsertBatchResult late_other = store.InsertBatch("reach", key, "third");
  EXPECT_EQ(late_other.outcome, InsertOutcome::kConflict);
  EXPECT_EQ(late_other.status, BatchStatus::kLearned);
  EXPECT_EQ(late_other.model_version, v.info.version);
}

TEST_P(StoreBackendTest, PendingBatchesInArrivalOrderAndMarking) {
  Store store = OpenStore();
  // Keys deliberately out of order: arrival order is what counts.
  const std::int64_t a = store.InsertBatch("s", {"r", 0, 9}, "a").batch_id;
  const std::int64_t b = store.InsertBatch("s", {"r", 0, 1}, "b").batch_id;
  const std::int64_t c = store.InsertBatch("s", {"q", 0, 5}, "c").batch_id;
  store.InsertBatch("other", {"r", 0, 0}, "x");
  std::vector<BatchRecord> pending = store.PendingBatches("s");
  ASSERT_EQ(pending.size(), 3u);
  EXPECT_EQ(pending[0].payload, "a");
  EXPECT_EQ(pending[1].payload, "b");
  EXPECT_EQ(pending[2].payload, "c");
  EXPECT_LT(pending[0].id, pending[1].id);
  EXPECT_LT(pending[1].id, pending[2].id);

  const std::int64_t v1 = store.AddModelVersion("s", OkVersion(std::nullopt, "m")).info.version;
  store.MarkBatchLearned(b, v1);
  store.MarkBatchFailed(a, "decode error: truncated");
  pending = store.PendingBatches("s");
  ASSERT_EQ(pending.size(), 1u);
  EXPECT_EQ(pending[0].id, c);

  const std::vector<BatchRecord> all = store.ListBatches("s");
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].status, BatchStatus::kFailed);
  EXPECT_EQ(all[0].error, "decode error: truncated");
  EXPECT_FALSE(all[0].model_version.has_value());
  EXPECT_EQ(all[1].status, BatchStatus::kLearned);
  EXPECT_EQ(all[1].model_version, v1);
  EXPECT_EQ(all[1].error, "");

  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.MarkBatchLearned(b, v1); }),
              HasSubstr("is learned, not queued"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.MarkBatchFailed(a, "again"); }),
              HasSubstr("is failed, not queued"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.MarkBatchLearned(999, v1); }),
              HasSubstr("unknown batch 999"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.MarkBatchLearned(c, 5); }),
              HasSubstr("model_version = 5: skill 's' has no such version"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.MarkBatchFailed(c, ""); }),
              HasSubstr("error = '': must not be empty"));
  const StoreCounts counts = store.Counts("s");
  EXPECT_EQ(counts.batches_queued, 1);
  EXPECT_EQ(counts.batches_learned, 1);
  EXPECT_EQ(counts.batches_failed, 1);
  EXPECT_EQ(counts.versions_ok, 1);
  EXPECT_EQ(store.Counts().batches_queued, 2);  // includes "other"
}

TEST_P(StoreBackendTest, VersionsIncreaseWithParentsAndLearnerState) {
  Store store = OpenStore();
  const std::int64_t b1 = store.InsertBatch("s", {"r", 0, 1}, "b1").batch_id;
  const std::int64_t b2 = store.InsertBatch("s", {"r", 0, 2}, "b2").batch_id;

  NewModelVersion first = OkVersion(std::nullopt, "model-1");
  first.learner_state = "state-1";
  first.learned_batches = {b1};
  const AddVersionResult r1 = store.AddModelVersion("s", first);
  NewModelVersion second = OkVersion(1, "model-2");
  second.learner_state = "state-2";
  second.learned_batches = {b2};
  const AddVersionResult r2 = store.AddModelVersion("s", second);
  const AddVersionResult r3 = store.AddModelVersion("s", OkVersion(2, "model-3"));
  // Numbering is per skill.
  const AddVersionResult other = store.AddModelVersion("t", OkVersion(std::nullopt, "t1"));

  EXPECT_EQ(r1.info.version, 1);
  EXPECT_EQ(r2.info.version, 2);
  EXPECT_EQ(r3.info.version, 3);
  EXPECT_EQ(other.info.version, 1);
  EXPECT_EQ(r1.activation, Activation::kActivated);
  EXPECT_EQ(r3.activation, Activation::kActivated);
  EXPECT_EQ(store.ActiveVersion("s"), 3);

  const std::vector<ModelVersionInfo> versions = store.ListVersions("s");
  ASSERT_EQ(versions.size(), 3u);
  EXPECT_FALSE(versions[0].parent_version.has_value());
  EXPECT_EQ(versions[1].parent_version, 1);
  EXPECT_EQ(versions[2].parent_version, 2);
  EXPECT_EQ(versions[2].k, 3);
  EXPECT_TRUE(versions[2].stable);
  EXPECT_EQ(versions[2].status, VersionStatus::kOk);

  const std::optional<ModelVersion> v2 = store.GetVersion("s", 2);
  ASSERT_TRUE(v2.has_value());
  EXPECT_EQ(v2->payload, "model-2");
  EXPECT_EQ(v2->info.created_at_ms, r2.info.created_at_ms);
  EXPECT_FALSE(store.GetVersion("s", 4).has_value());
  EXPECT_EQ(store.GetLearnerState("s", 1), "state-1");
  EXPECT_EQ(store.GetLearnerState("s", 2), "state-2");
  EXPECT_FALSE(store.GetLearnerState("s", 3).has_value());

  // The batches named in the version were marked in the same transaction.
  EXPECT_EQ(store.FindBatch("s", {"r", 0, 1})->model_version, 1);
  EXPECT_EQ(store.FindBatch("s", {"r", 0, 2})->status, BatchStatus::kLearned);
  EXPECT_TRUE(store.PendingBatches("s").empty());

  // A missing parent, a learned batch of another skill or one already learned: rejected, and
  // the version number is not consumed.
  EXPECT_THAT(
      ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", OkVersion(9, "x")); }),
      HasSubstr("parent_version = 9: skill 's' has no such version"));
  const std::int64_t tb = store.InsertBatch("t", {"r", 0, 1}, "t").batch_id;
  NewModelVersion wrong = OkVersion(3, "x");
  wrong.learned_batches = {tb};
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", wrong); }),
              HasSubstr("belongs to skill 't', not 's'"));
  wrong.learned_batches = {b1};
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.AddModelVersion("s", wrong); }),
              HasSubstr("is learned, not queued"));
  EXPECT_EQ(store.ListVersions("s").size(), 3u);
  EXPECT_EQ(store.AddModelVersion("s", OkVersion(3, "model-4")).info.version, 4);
  EXPECT_EQ(store.FindBatch("t", {"r", 0, 1})->status, BatchStatus::kQueued);
}

TEST_P(StoreBackendTest, FailedVersionsAreStoredButNeverActive) {
  Store store = OpenStore();
  const std::int64_t b = store.InsertBatch("s", {"r", 0, 1}, "b").batch_id;
  NewModelVersion failed = FailedVersion(std::nullopt, "covariance 2 not positive definite");
  failed.learned_batches = {b};
  const AddVersionResult r1 = store.AddModelVersion("s", failed);
  EXPECT_EQ(r1.info.version, 1);
  EXPECT_EQ(r1.activation, Activation::kNotOk);
  EXPECT_FALSE(store.ActiveVersion("s").has_value());
  const std::optional<ModelVersion> stored = store.GetVersion("s", 1);
  ASSERT_TRUE(stored.has_value());
  EXPECT_EQ(stored->info.status, VersionStatus::kFailed);
  EXPECT_EQ(stored->info.failure_reason, "covariance 2 not positive definite");
  EXPECT_EQ(stored->payload, "bad model");
  const BatchRecord batch = *store.FindBatch("s", {"r", 0, 1});
  EXPECT_EQ(batch.status, BatchStatus::kFailed);
  EXPECT_EQ(batch.error, "covariance 2 not positive definite");
  EXPECT_EQ(batch.model_version, 1);

  EXPECT_EQ(store.AddModelVersion("s", OkVersion(std::nullopt, "good")).activation,
            Activation::kActivated);
  EXPECT_EQ(store.AddModelVersion("s", FailedVersion(2, "unstable")).activation,
            Activation::kNotOk);
  EXPECT_EQ(store.ActiveVersion("s"), 2);  // the failed version 3 did not move it
  EXPECT_EQ(store.Unpin("s"), 2);          // latest ok, not latest
  const StoreCounts counts = store.Counts("s");
  EXPECT_EQ(counts.versions_ok, 1);
  EXPECT_EQ(counts.versions_failed, 2);
  EXPECT_EQ(store.GetSkill("s")->latest_version, 3);
}

TEST_P(StoreBackendTest, PinToFailedOrMissingVersionIsRejected) {
  Store store = OpenStore();
  store.AddModelVersion("s", OkVersion(std::nullopt, "1"));
  store.AddModelVersion("s", FailedVersion(1, "priors do not sum to 1"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.SetActive("s", 2); }),
              HasSubstr("version 2 of skill 's' failed (priors do not sum to 1): only ok "
                        "versions can be active"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.SetActive("s", 7); }),
              HasSubstr("SetActive version = 7: skill 's' has no such version"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.SetActive("nope", 1); }),
              HasSubstr("unknown skill 'nope'"));
  EXPECT_EQ(store.ActiveVersion("s"), 1);
  EXPECT_FALSE(store.GetSkill("s")->pinned);
}

TEST_P(StoreBackendTest, PinRollbackAndUnpin) {
  Store store = OpenStore();
  store.AddModelVersion("s", OkVersion(std::nullopt, "1"));  // 1 ok
  store.AddModelVersion("s", OkVersion(1, "2"));             // 2 ok
  store.AddModelVersion("s", FailedVersion(2, "unstable"));  // 3 failed
  store.AddModelVersion("s", OkVersion(2, "4"));             // 4 ok
  EXPECT_EQ(store.ActiveVersion("s"), 4);

  // Rollback skips the failed version 3 and pins.
  EXPECT_EQ(store.Rollback("s"), 2);
  EXPECT_EQ(store.ActiveVersion("s"), 2);
  EXPECT_TRUE(store.GetSkill("s")->pinned);
  // While pinned, a new ok version is stored but does not move the alias.
  const AddVersionResult r5 = store.AddModelVersion("s", OkVersion(2, "5"));
  EXPECT_EQ(r5.info.version, 5);
  EXPECT_EQ(r5.activation, Activation::kPinned);
  EXPECT_EQ(store.ActiveVersion("s"), 2);
  // Rollback is relative to the active version, not the latest.
  EXPECT_EQ(store.Rollback("s"), 1);
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.Rollback("s"); }),
              HasSubstr("skill 's' has no ok version before its active version 1"));
  EXPECT_EQ(store.ActiveVersion("s"), 1);
  // Pinning forward to a later version.
  store.SetActive("s", 4);
  EXPECT_EQ(store.ActiveVersion("s"), 4);
  // Unpin follows the latest ok version again, and so do new versions.
  EXPECT_EQ(store.Unpin("s"), 5);
  EXPECT_FALSE(store.GetSkill("s")->pinned);
  EXPECT_EQ(store.AddModelVersion("s", OkVersion(5, "6")).activation, Activation::kActivated);
  EXPECT_EQ(store.ActiveVersion("s"), 6);

  // A skill with batches only has nothing to roll back from.
  store.InsertBatch("fresh", {"r", 0, 0}, "");
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.Rollback("fresh"); }),
              HasSubstr("skill 'fresh' has no active version"));
}

TEST_P(StoreBackendTest, ReopenSeesEverything) {
  {
    Store store = OpenStore();
    store.InsertBatch("s", {"r", 1, 1}, "b1");
    const std::int64_t b2 = store.InsertBatch("s", {"r", 1, 2}, "b2").batch_id;
    NewModelVersion v = OkVersion(std::nullopt, "model");
    v.learner_state = "state";
    v.learned_batches = {b2};
    store.AddModelVersion("s", v);
    store.AddModelVersion("s", OkVersion(1, "model-2"));
    store.SetActive("s", 1);
    store.InsertBatch("t", {"r", 1, 1}, "t1");
  }
  Store store = OpenStore();
  const std::vector<SkillInfo> skills = store.ListSkills();
  ASSERT_EQ(skills.size(), 2u);
  EXPECT_EQ(skills[0].name, "s");
  EXPECT_EQ(skills[0].active_version, 1);
  EXPECT_TRUE(skills[0].pinned);
  EXPECT_EQ(skills[0].latest_version, 2);
  EXPECT_EQ(skills[1].name, "t");
  EXPECT_FALSE(skills[1].active_version.has_value());
  ASSERT_EQ(store.PendingBatches("s").size(), 1u);
  EXPECT_EQ(store.PendingBatches("s")[0].payload, "b1");
  EXPECT_EQ(store.GetVersion("s", 2)->payload, "model-2");
  EXPECT_EQ(store.GetLearnerState("s", 1), "state");
  EXPECT_EQ(store.InsertBatch("s", {"r", 1, 2}, "b2").outcome, InsertOutcome::kDuplicate);
  EXPECT_EQ(store.InsertBatch("s", {"r", 1, 2}, "again").outcome, InsertOutcome::kConflict);
  // Numbering continues where it stopped.
  EXPECT_EQ(store.AddModelVersion("s", OkVersion(2, "model-3")).info.version, 3);
}

// A child process inserts batches one after another and writes a byte to a pipe after each
// InsertBatch returns; the parent reads some bytes, SIGKILLs the child mid-stream and reopens
// the store: every acknowledged batch is there, intact, and the store is consistent.
TEST_P(StoreBackendTest, AcknowledgedBatchesSurviveKill9) {
  { Store create = OpenStore(); }  // the file exists before the child starts
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(pipe_fds[0]);
    try {
      Store store = OpenStore();
      for (int i = 0; i < 1000000; ++i) {
        store.InsertBatch("s", {"robot", 1, i}, "payload-" + std::to_string(i));
        const char ack = 'A';
        if (::write(pipe_fds[1], &ack, 1) != 1) ::_exit(2);
      }
    } catch (...) {
      const char error = 'E';
      (void)!::write(pipe_fds[1], &error, 1);
    }
    ::_exit(1);
  }
  ::close(pipe_fds[1]);
  constexpr int kAcknowledged = 25;
  for (int i = 0; i < kAcknowledged; ++i) {
    char byte = 0;
    ASSERT_EQ(::read(pipe_fds[0], &byte, 1), 1) << "child died early";
    ASSERT_EQ(byte, 'A') << "child failed to insert batch " << i;
  }
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ::close(pipe_fds[0]);
  ASSERT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(WTERMSIG(status), SIGKILL);

  Store store = OpenStore();  // integrity check included
  const std::vector<BatchRecord> batches = store.PendingBatches("s");
  ASSERT_GE(batches.size(), static_cast<std::size_t>(kAcknowledged));
  // Committed batches form a prefix of the sequence: nothing torn, nothing skipped.
  for (std::size_t i = 0; i < batches.size(); ++i) {
    EXPECT_EQ(batches[i].key.sequence, static_cast<std::int64_t>(i));
    EXPECT_EQ(batches[i].payload, "payload-" + std::to_string(i));
  }
  EXPECT_EQ(store.InsertBatch("s", {"robot", 1, 0}, "payload-0").outcome,
            InsertOutcome::kDuplicate);
}

TEST_P(StoreBackendTest, DeleteSkillCascades) {
  Store store = OpenStore();
  const std::int64_t b = store.InsertBatch("s", {"r", 0, 1}, "b").batch_id;
  store.InsertBatch("s", {"r", 0, 2}, "queued");
  NewModelVersion v = OkVersion(std::nullopt, "m");
  v.learner_state = "state";
  v.learned_batches = {b};
  store.AddModelVersion("s", v);
  store.AddModelVersion("s", FailedVersion(1, "unstable"));
  store.AddModelVersion("s", OkVersion(1, "m3"));
  store.Rollback("s");
  store.InsertBatch("keep", {"r", 0, 1}, "k");
  store.AddModelVersion("keep", OkVersion(std::nullopt, "k1"));

  EXPECT_EQ(store.DeleteSkill("s"), DeleteOutcome::kDeleted);
  EXPECT_EQ(store.DeleteSkill("s"), DeleteOutcome::kNotFound);
  EXPECT_FALSE(store.GetSkill("s").has_value());
  EXPECT_FALSE(store.FindBatch("s", {"r", 0, 1}).has_value());
  EXPECT_FALSE(store.GetVersion("s", 1).has_value());
  EXPECT_FALSE(store.GetLearnerState("s", 1).has_value());
  const StoreCounts counts = store.Counts();
  EXPECT_EQ(counts.skills, 1);
  EXPECT_EQ(counts.batches_queued + counts.batches_learned + counts.batches_failed, 1);
  EXPECT_EQ(counts.versions_ok + counts.versions_failed, 1);
  EXPECT_EQ(store.ActiveVersion("keep"), 1);

  // A skill of the same name starts afresh, and batch ids are never reused.
  const InsertBatchResult again = store.InsertBatch("s", {"r", 0, 1}, "new");
  EXPECT_EQ(again.outcome, InsertOutcome::kInserted);
  EXPECT_GT(again.batch_id, b);
  EXPECT_EQ(store.AddModelVersion("s", OkVersion(std::nullopt, "n")).info.version, 1);
}

TEST_P(StoreBackendTest, VersionsKeepTheirParametersMetricsTagsAndNote) {
  Store store = OpenStore();
  NewModelVersion v = OkVersion(std::nullopt, "m1");
  v.parameters = R"({"variant":"O1","clustering":"pcgmm"})";
  v.metrics = R"({"e_dot":0.04})";
  store.AddModelVersion("s", v);
  store.AddModelVersion("s", OkVersion(1, "m2"));

  EXPECT_TRUE(store.TagVersion("s", 1, "production"));
  EXPECT_TRUE(store.TagVersion("s", 1, "checked on r2"));
  EXPECT_FALSE(store.TagVersion("s", 1, "production")) << "a tag twice is one tag";
  EXPECT_TRUE(store.TagVersion("s", 2, "candidate"));
  store.SetVersionNote("s", 1, "first good model\nreviewed by A.");

  std::vector<ModelVersionInfo> versions = store.ListVersions("s");
  ASSERT_EQ(versions.size(), 2u);
  EXPECT_EQ(versions[0].parameters, v.parameters);
  EXPECT_EQ(versions[0].metrics, v.metrics);
  EXPECT_EQ(versions[0].tags, (std::vector<std::string>{"checked on r2", "production"}));
  EXPECT_EQ(versions[0].note, "first good model\nreviewed by A.");
  EXPECT_EQ(versions[1].tags, std::vector<std::string>{"candidate"});
  EXPECT_EQ(versions[1].parameters, "");
  EXPECT_EQ(versions[1].note, "");
  EXPECT_EQ(store.GetVersion("s", 1)->info.tags, versions[0].tags);

  EXPECT_TRUE(store.UntagVersion("s", 1, "production"));
  EXPECT_FALSE(store.UntagVersion("s", 1, "production"));
  store.SetVersionNote("s", 1, "");
  EXPECT_EQ(store.GetVersion("s", 1)->info.tags, std::vector<std::string>{"checked on r2"});
  EXPECT_EQ(store.GetVersion("s", 1)->info.note, "");

  // Every rejection names the field, the value and the rule, and changes nothing.
  using core::InvalidArgument;
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.TagVersion("s", 9, "x"); }),
              HasSubstr("version = 9: skill 's' has no such version"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.TagVersion("nope", 1, "x"); }),
              HasSubstr("unknown skill 'nope'"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.TagVersion("s", 1, ""); }),
              HasSubstr("tag = '': must be 1 to 64 bytes of printable text"));
  EXPECT_THAT(
      ThrownMessage<InvalidArgument>([&] { store.TagVersion("s", 1, std::string(65, 'a')); }),
      HasSubstr("must be 1 to 64 bytes"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.TagVersion("s", 1, "a\tb"); }),
              HasSubstr("printable"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.UntagVersion("s", 1, " padded"); }),
              HasSubstr("without leading or trailing spaces"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>(
                  [&] { store.SetVersionNote("s", 1, std::string(kMaxNoteBytes + 1, 'n')); }),
              HasSubstr("note (4097 bytes): must be at most 4096 bytes"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.SetVersionNote("s", 1, "bell\a"); }),
              HasSubstr("printable text"));
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.SetVersionNote("s", 3, "n"); }),
              HasSubstr("version = 3: skill 's' has no such version"));
  for (std::int64_t i = 1; i < kMaxTagsPerVersion; ++i) {
    ASSERT_TRUE(store.TagVersion("s", 1, "t" + std::to_string(i)));
  }
  EXPECT_THAT(ThrownMessage<InvalidArgument>([&] { store.TagVersion("s", 1, "one too many"); }),
              HasSubstr("already has 32 tags, the most allowed"));
  EXPECT_FALSE(store.TagVersion("s", 1, "t1")) << "a tag it has is still no error";
  EXPECT_EQ(store.GetVersion("s", 1)->info.tags.size(), static_cast<std::size_t>(32));

  // Tags go with their skill.
  EXPECT_EQ(store.DeleteSkill("s"), DeleteOutcome::kDeleted);
  store.AddModelVersion("s", OkVersion(std::nullopt, "again"));
  EXPECT_TRUE(store.GetVersion("s", 1)->info.tags.empty());
}

TEST_P(StoreBackendTest, ConcurrentInsertsAreAllStored) {
  constexpr int kPerThread = 150;
  Store shared = OpenStore();
  Store second = OpenStore();  // another connection to the same file
  auto insert = [](Store& store, const std::string& robot) {
    for (int i = 0; i < kPerThread; ++i) {
      store.InsertBatch("s", {robot, 0, i}, robot + std::to_string(i));
    }
  };
  std::thread t1(insert, std::ref(shared), "a");
  std::thread t2(insert, std::ref(shared), "b");
  std::thread t3(insert, std::ref(second), "c");
  t1.join();
  t2.join();
  t3.join();
  const std::vector<BatchRecord> batches = shared.PendingBatches("s");
  ASSERT_EQ(batches.size(), static_cast<std::size_t>(3 * kPerThread));
  std::vector<int> next(3, 0);  // per robot, sequences arrive in order
  for (const BatchRecord& b : batches) {
    const int r = b.key.robot[0] - 'a';
    ASSERT_GE(r, 0);
    ASSERT_LT(r, 3);
    EXPECT_EQ(b.key.sequence, next[static_cast<std::size_t>(r)]++);
    EXPECT_EQ(b.payload, b.key.robot + std::to_string(b.key.sequence));
  }
  EXPECT_EQ(second.Counts().batches_queued, 3 * kPerThread);
}

TEST_F(StoreTest, GarbageFileIsRejected) {
  fs::create_directories(path_.parent_path());
  {
    std::ofstream f(path_, std::ios::binary);
    for (int i = 0; i < 1000; ++i) f << "this is not a database, it is a text file\n";
  }
  const std::string message = ThrownMessage<StoreError>([&] { Store::Open(path_); });
  EXPECT_THAT(message, HasSubstr("is not an Attractor store"));
  EXPECT_THAT(message, HasSubstr("file is not a database"));
  EXPECT_THAT(message, HasSubstr(path_.string()));
}

TEST_F(StoreTest, DamagedPageIsRejected) {
  {
    Store store = Store::Open(path_);
    for (int i = 0; i < 50; ++i) store.InsertBatch("s", {"r", 0, i}, std::string(300, 'x'));
  }  // the last connection checkpoints the WAL into the file
  ASSERT_GT(fs::file_size(path_), 3u * 4096u);
  Patch(path_, 2 * 4096, std::string(4096, '\xAB'));  // page 3: a b-tree page
  const std::string message = ThrownMessage<StoreError>([&] { Store::Open(path_); });
  EXPECT_THAT(message, HasSubstr(path_.string()));
  EXPECT_THAT(message, ::testing::AnyOf(HasSubstr("integrity check"), HasSubstr("malformed")));
}

TEST_P(StoreBackendTest, AStoreHasOneIdentityAcrossOpens) {
  std::string id;
  {
    Store store = OpenStore();
    id = store.StoreId();
  }
  EXPECT_EQ(id.size(), 32u) << id;
  EXPECT_EQ(OpenStore().StoreId(), id);
  EXPECT_NE(OpenOther().StoreId(), id) << "another store, another identity";
}

TEST_F(StoreTest, ForeignDatabaseAndNewerSchemaAreRejected) {
  { Store store = Store::Open(path_); }
  // The SQLite header stores user_version at byte 60 and application_id at byte 68.
  Patch(path_, 60, BigEndian32(Store::kSchemaVersion + 1));
  EXPECT_THAT(ThrownMessage<StoreError>([&] { Store::Open(path_); }),
              HasSubstr("has schema version " + std::to_string(Store::kSchemaVersion + 1) +
                        ", newer than this build supports (" +
                        std::to_string(Store::kSchemaVersion) + ")"));
  Patch(path_, 60, BigEndian32(Store::kSchemaVersion));
  Patch(path_, 68, BigEndian32(0x12345678));
  EXPECT_THAT(ThrownMessage<StoreError>([&] { Store::Open(path_); }),
              HasSubstr("is not an Attractor store: it is an SQLite database with "
                        "application_id 305419896"));
  Patch(path_, 68, BigEndian32(0x41545452));
  EXPECT_NO_THROW(Store::Open(path_));
}

// A store of schema 3 (before the registry's columns and tags) is migrated on open: its versions
// read with nothing recorded, and take tags and notes.
TEST_F(StoreTest, AStoreOfSchema3IsMigratedWithItsVersions) {
  {
    Store store = Store::Open(path_);
    store.InsertBatch("s", {"r", 0, 1}, "b");
    store.AddModelVersion("s", OkVersion(std::nullopt, "m1"));
  }
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
    char* error = nullptr;
    const int rc = sqlite3_exec(db,
                                "DROP INDEX model_versions_by_parent;"
                                "ALTER TABLE skills DROP COLUMN thinned_versions;"
                                "ALTER TABLE skills DROP COLUMN thinned_batches;"
                                "ALTER TABLE model_versions DROP COLUMN thinned_batches;"
                                "PRAGMA auto_vacuum = NONE;"
                                "VACUUM;"
                                "DROP TABLE version_batches;"
                                "ALTER TABLE batches DROP COLUMN review;"
                                "ALTER TABLE batches DROP COLUMN review_reason;"
                                "ALTER TABLE batches DROP COLUMN resemblance;"
                                "ALTER TABLE batches DROP COLUMN demos;"
                                "ALTER TABLE batches DROP COLUMN samples;"
                                "ALTER TABLE model_versions DROP COLUMN review;"
                                "ALTER TABLE model_versions DROP COLUMN review_reason;"
                                "ALTER TABLE model_versions DROP COLUMN lineage_base;"
                                "DROP TABLE version_tags;"
                                "ALTER TABLE model_versions DROP COLUMN parameters;"
                                "ALTER TABLE model_versions DROP COLUMN metrics;"
                                "ALTER TABLE model_versions DROP COLUMN note;"
                                "PRAGMA user_version = 3;",
                                nullptr, nullptr, &error);
    const std::string message = error != nullptr ? error : "";
    sqlite3_free(error);
    sqlite3_close(db);
    ASSERT_EQ(rc, SQLITE_OK) << message;
  }
  Store store = Store::Open(path_);
  const std::vector<ModelVersionInfo> versions = store.ListVersions("s");
  ASSERT_EQ(versions.size(), 1u);
  EXPECT_EQ(versions[0].parameters, "");
  EXPECT_TRUE(versions[0].tags.empty());
  EXPECT_EQ(store.GetVersion("s", 1)->payload, "m1");
  EXPECT_TRUE(store.TagVersion("s", 1, "kept"));
  EXPECT_EQ(store.ListVersions("s")[0].tags, std::vector<std::string>{"kept"});
  EXPECT_EQ(store.Counts("s").versions_thinned, 0);
  EXPECT_EQ(testing::SqlitePragma(path_, "auto_vacuum"), 2)
      << "converted to incremental vacuum when migrated";
}

TEST_F(StoreTest, DirectoryAsPathIsRejected) {
  fs::create_directories(path_);
  EXPECT_THAT(ThrownMessage<StoreError>([&] { Store::Open(path_); }),
              HasSubstr("store '" + path_.string() + "'"));
}

TEST_P(StoreBackendTest, MovedStoreKeepsWorking) {
  Store a = OpenStore();
  a.InsertBatch("s", {"r", 0, 0}, "x");
  Store b = std::move(a);
  EXPECT_EQ(b.Counts().batches_queued, 1);
  EXPECT_EQ(ToString(InsertOutcome::kDuplicate), "duplicate");
  EXPECT_EQ(ToString(InsertOutcome::kConflict), "conflict");
  EXPECT_EQ(ToString(BatchStatus::kLearned), "learned");
  EXPECT_EQ(ToString(VersionStatus::kFailed), "failed");
  EXPECT_EQ(ToString(Activation::kPinned), "pinned");
}

std::int64_t NowForTest() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Spins (no sleep) until the system clock has passed `ms` (Unix ms): a lease with that expiry has
// then expired.
void UntilClockPasses(std::int64_t ms) {
  while (std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
             .count() <= ms) {
    std::this_thread::yield();
  }
}

constexpr std::int64_t kLongTtl = 600'000;  // outlives the test

// Daemons sharing a store divide its skills: the least loaded live daemon takes a new skill, the
// owner renews, nobody takes a live lease, and a released one goes to another with a larger token.
TEST_P(StoreBackendTest, LeasesGoToTheLeastLoadedDaemonAndChangeOwnerWithALargerToken) {
  Store store = OpenStore();
  EXPECT_TRUE(store.Heartbeat("d1", kLongTtl).empty());
  const Lease first = store.ClaimSkill("a", "d1", kLongTtl);
  EXPECT_EQ(first.owner, "d1");
  EXPECT_EQ(first.token, 1);
  EXPECT_EQ(store.ClaimSkill("a", "d2", kLongTtl).owner, "d1") << "a live lease is not taken";
  store.Heartbeat("d2", kLongTtl);
  // d1 holds one skill, d2 none: a new skill is d2's, even when d1 asks first.
  const Lease given = store.ClaimSkill("b", "d1", kLongTtl);
  EXPECT_EQ(given.owner, "d2");
  EXPECT_EQ(given.token, 1);
  EXPECT_EQ(store.ClaimSkill("b", "d2", kLongTtl).owner, "d2");
  EXPECT_EQ(store.ClaimSkill("b", "d1", kLongTtl).owner, "d2");
  // Equal loads: the smaller id.
  EXPECT_EQ(store.ClaimSkill("c", "d2", kLongTtl).owner, "d1");
  EXPECT_EQ(store.ClaimSkill("c", "d1", kLongTtl).owner, "d1");
  // Renewal keeps the token.
  EXPECT_EQ(store.ClaimSkill("a", "d1", kLongTtl).token, 1);
  const std::vector<Lease> held = store.Heartbeat("d1", kLongTtl);
  ASSERT_EQ(held.size(), 2u);
  EXPECT_EQ(held[0].skill, "a");
  EXPECT_EQ(held[1].skill, "c");

  store.ReleaseLeases("d1");  // a clean stop
  const Lease taken = store.ClaimSkill("a", "d2", kLongTtl);
  EXPECT_EQ(taken.owner, "d2");
  EXPECT_EQ(taken.token, 2);
  const std::vector<Lease> all = store.ListLeases();
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].owner, "d2");
  EXPECT_EQ(all[2].owner, "d1");  // c: released, free for whoever claims it
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.ClaimSkill("a", "", 1); }),
              HasSubstr("ClaimSkill daemon = '': must not be empty"));
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { store.Heartbeat("d1", 0); }),
              HasSubstr("Heartbeat ttl_ms = 0: must be >= 1"));
}

// An owner that stops renewing loses the skill once its lease expires, and from then on its
// fenced writes fail with LeaseLost and write nothing, even though it never heard of the loss.
TEST_P(StoreBackendTest, AnOwnerWhoseLeaseWasTakenCannotWrite) {
  Store old_owner = OpenStore();
  old_owner.FenceWrites("d1");
  EXPECT_THAT(ThrownMessage<LeaseLost>([&] {
                old_owner.InsertBatch("s", {"r", 1, 1}, "x");
              }),
              HasSubstr("no longer holds skill 's' (the skill has no lease)"));
  const Lease lease = old_owner.ClaimSkill("s", "d1", 1);  // expires at once
  ASSERT_EQ(lease.owner, "d1");
  UntilClockPasses(lease.expires_at_ms);
  EXPECT_THAT(ThrownMessage<LeaseLost>([&] {
                old_owner.InsertBatch("s", {"r", 1, 1}, "x");
              }),
              HasSubstr("the lease expired"));
  EXPECT_EQ(old_owner.Heartbeat("d1", kLongTtl).size(), 1u) << "nobody took it: renewed";
  EXPECT_EQ(old_owner.InsertBatch("s", {"r", 1, 1}, "x").outcome, InsertOutcome::kInserted);

  Store new_owner = OpenStore();
  new_owner.FenceWrites("d2");
  old_owner.ClaimSkill("s", "d1", 1);
  UntilClockPasses(NowForTest() + 1);
  // d1 was last seen over 1 ms ago: with a 1 ms time to live it is not live, its lease expired.
  const Lease taken = new_owner.ClaimSkill("s", "d2", 1);
  ASSERT_EQ(taken.owner, "d2");
  EXPECT_EQ(taken.token, 2);
  new_owner.Heartbeat("d2", kLongTtl);
  try {
    old_owner.InsertBatch("s", {"r", 1, 2}, "stale");
    ADD_FAILURE() << "the old owner wrote after losing its lease";
  } catch (const LeaseLost& e) {
    EXPECT_EQ(e.skill(), "s");
    EXPECT_TRUE(e.transient());
    EXPECT_THAT(e.what(), HasSubstr("daemon \"d2\" holds it (token 2)"));
  }
  EXPECT_THROW(old_owner.AddModelVersion("s", OkVersion(std::nullopt, "m")), LeaseLost);
  EXPECT_THROW(old_owner.DeleteSkill("s"), LeaseLost);
  EXPECT_TRUE(old_owner.Heartbeat("d1", kLongTtl).empty());
  EXPECT_EQ(new_owner.PendingBatches("s").size(), 1u) << "nothing of the old owner's was written";
  EXPECT_EQ(new_owner.AddModelVersion("s", OkVersion(std::nullopt, "m")).info.version, 1);
  // An unfenced store (one daemon on its own file) writes without leases.
  Store unfenced = OpenStore();
  EXPECT_EQ(unfenced.InsertBatch("t", {"r", 1, 1}, "y").outcome, InsertOutcome::kInserted);
}

// ---- PostgreSQL only -----------------------------------------------------------------------

class PostgresStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::PostgresServer& server = testing::PostgresServer::Get();
    if (!server.available()) {
      if (testing::PostgresServer::required()) FAIL() << server.why();
      GTEST_SKIP() << server.why();
    }
  }
  void TearDown() override { testing::PostgresServer::Get().DropDatabases(); }
  std::string NewDatabase() {
    return testing::PostgresServer::Get().NewDatabase(
        ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  // The database name of a URI made by NewDatabase.
  static std::string NameOf(const std::string& uri) {
    const std::size_t slash = uri.find("@/") + 2;
    return uri.substr(slash, uri.find('?') - slash);
  }
};

TEST_F(PostgresStoreTest, ADatabaseOfAnotherApplicationOrSchemaIsRefused) {
  testing::PostgresServer& server = testing::PostgresServer::Get();
  const std::string foreign = NewDatabase();
  server.Sql("CREATE TABLE orders (id INT)", NameOf(foreign));
  std::string message = ThrownMessage<StoreError>([&] { Store::Connect(foreign); });
  EXPECT_THAT(message, HasSubstr("is not an Attractor store: the database has 1 tables"));
  EXPECT_THAT(message, HasSubstr("/" + NameOf(foreign) + "'"));

  const std::string uri = NewDatabase();
  { Store store = Store::Connect(uri); }
  const std::string newer = std::to_string(Store::kSchemaVersion + 1);
  server.Sql("UPDATE store_info SET value = '" + newer + "' WHERE key = 'schema_version'",
             NameOf(uri));
  EXPECT_THAT(ThrownMessage<StoreError>([&] { Store::Connect(uri); }),
              HasSubstr("has schema version '" + newer + "', which this build does not read (it " +
                        "reads 3 to " + std::to_string(Store::kSchemaVersion) + ")"));
  server.Sql("UPDATE store_info SET value = 'billing' WHERE key = 'application'", NameOf(uri));
  EXPECT_THAT(ThrownMessage<StoreError>([&] { Store::Connect(uri); }),
              HasSubstr("its store_info table has application 'billing', expected 'attractor'"));
  server.Sql(
      "UPDATE store_info SET value = CASE key WHEN 'application' THEN 'attractor' "
      "ELSE '" +
          std::to_string(Store::kSchemaVersion) +
          "' END WHERE key IN ('application', 'schema_version')",
      NameOf(uri));
  EXPECT_NO_THROW(Store::Connect(uri));
}

TEST_F(PostgresStoreTest, AStoreOfSchema3IsMigratedWithItsVersions) {
  testing::PostgresServer& server = testing::PostgresServer::Get();
  const std::string uri = NewDatabase();
  {
    Store store = Store::Connect(uri);
    store.AddModelVersion("s", OkVersion(std::nullopt, "m1"));
  }
  server.Sql(
      "DROP INDEX model_versions_by_parent; ALTER TABLE skills DROP COLUMN thinned_versions, DROP "
      "COLUMN thinned_batches; ALTER TABLE model_versions DROP COLUMN thinned_batches; "
      "DROP TABLE version_batches; ALTER TABLE batches DROP COLUMN review, DROP COLUMN "
      "review_reason, DROP COLUMN resemblance, DROP COLUMN demos, DROP COLUMN samples; ALTER "
      "TABLE model_versions DROP COLUMN review, DROP COLUMN review_reason, DROP COLUMN "
      "lineage_base; "
      "DROP TABLE version_tags; ALTER TABLE model_versions DROP COLUMN parameters, DROP COLUMN "
      "metrics, DROP COLUMN note; UPDATE store_info SET value = '3' WHERE key = "
      "'schema_version'",
      NameOf(uri));
  Store store = Store::Connect(uri);
  ASSERT_EQ(store.ListVersions("s").size(), 1u);
  EXPECT_EQ(store.ListVersions("s")[0].metrics, "");
  EXPECT_TRUE(store.TagVersion("s", 1, "kept"));
  EXPECT_EQ(store.GetVersion("s", 1)->info.tags, std::vector<std::string>{"kept"});
  EXPECT_THAT(server.Sql("SELECT value FROM store_info WHERE key = 'schema_version'", NameOf(uri)),
              ::testing::StartsWith(std::to_string(Store::kSchemaVersion)));
}

TEST_F(PostgresStoreTest, AnUnreachableServerIsTransientAndTheMessageHidesThePassword) {
  const std::string uri = "postgresql://robot:s3cret@/attractor?host=/nonexistent-folder&port=5432";
  try {
    Store::Connect(uri);
    ADD_FAILURE() << "connected to a server that does not exist";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.transient()) << e.what();
    EXPECT_THAT(e.what(),
                HasSubstr("store 'postgresql://robot@/nonexistent-folder:5432/attractor'"));
    EXPECT_THAT(e.what(), HasSubstr("cannot connect"));
    EXPECT_THAT(e.what(), ::testing::Not(HasSubstr("s3cret")));
  }
  EXPECT_THAT(ThrownMessage<core::InvalidArgument>([&] { Store::Connect("/var/lib/a.db"); }),
              HasSubstr("must start with postgresql:// or postgres://"));
  EXPECT_TRUE(Store::IsDatabaseUri("postgres://h/db"));
  EXPECT_FALSE(Store::IsDatabaseUri("attractor.db"));
}

// The server ends the store's connection (as a restart or a failover does): the next call fails
// with a transient error, nothing committed is lost, and the call after it reconnects.
TEST_F(PostgresStoreTest, ALostConnectionIsTransientAndTheNextCallReconnects) {
  const std::string uri = NewDatabase();
  Store store = Store::Connect(uri);
  store.InsertBatch("s", {"r", 1, 1}, "one");
  testing::PostgresServer::Get().Sql(
      "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '" + NameOf(uri) +
      "' AND pid <> pg_backend_pid()");
  try {
    store.InsertBatch("s", {"r", 1, 2}, "two");
    // libpq may notice the closed socket only now: then the insert was re-sent on a new one.
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.transient()) << e.what();
  }
  store.InsertBatch("s", {"r", 1, 3}, "three");
  const std::vector<BatchRecord> batches = store.PendingBatches("s");
  ASSERT_GE(batches.size(), 2u);
  EXPECT_EQ(batches.front().payload, "one");
  EXPECT_EQ(batches.back().payload, "three");
}

// A daemon paused (SIGSTOP, a frozen VM) inside a transaction holds the store's write lock: the
// server ends that transaction once it has idled 10 s (the session setting every store
// connection makes), so another daemon's write waits for it, then goes through, and the paused
// connection's next statement fails with a transient error. Without the setting the write
// would wait for ever (the test's timeout).
TEST_F(PostgresStoreTest, AConnectionPausedInsideATransactionDoesNotBlockTheOthers) {
  const std::string uri = NewDatabase();
  Store store = Store::Connect(uri);
  const internal::PgConnection paused(uri);
  paused.Begin();  // takes the write lock, then sends nothing more
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(store.InsertBatch("s", {"r", 1, 1}, "one").outcome, InsertOutcome::kInserted);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(waited, 5.0) << "the write did not wait for the paused transaction's lock";
  try {
    paused.Exec("SELECT 1", "run a statement after the pause");
    ADD_FAILURE() << "the paused transaction was not ended";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.transient()) << e.what();
  }
  ASSERT_EQ(store.PendingBatches("s").size(), 1u);
}

// Two daemons' stores on one database: versions of a skill are numbered without gaps or
// duplicates, because every write takes the store's write lock.
TEST_F(PostgresStoreTest, TwoConnectionsNumberVersionsWithoutGaps) {
  const std::string uri = NewDatabase();
  Store a = Store::Connect(uri);
  Store b = Store::Connect(uri);
  EXPECT_EQ(a.StoreId(), b.StoreId());
  constexpr int kEach = 40;
  auto add = [](Store& store) {
    for (int i = 0; i < kEach; ++i) store.AddModelVersion("s", OkVersion(std::nullopt, "m"));
  };
  std::thread ta(add, std::ref(a));
  std::thread tb(add, std::ref(b));
  ta.join();
  tb.join();
  const std::vector<ModelVersionInfo> versions = a.ListVersions("s");
  ASSERT_EQ(versions.size(), static_cast<std::size_t>(2 * kEach));
  for (std::size_t i = 0; i < versions.size(); ++i) {
    EXPECT_EQ(versions[i].version, static_cast<std::int64_t>(i) + 1);
  }
  EXPECT_EQ(b.ActiveVersion("s"), 2 * kEach);
}

}  // namespace
}  // namespace attractor::server
