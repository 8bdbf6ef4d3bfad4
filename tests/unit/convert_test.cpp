// Tests of the wire conversions (attractor/dds/convert.hpp): core -> wire -> core round trips of
// models and batches bit for bit, the row-major layout on the wire, and every rejection path of
// FromWire with its message.

#include "attractor/dds/convert.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "attractor/dds/sequence.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"
#include "exception_message.hpp"
#include "model_fixtures.hpp"

namespace attractor::dds {
namespace {

// The names and the clock moved to the model library (attractor/model/names.hpp).
using core::BatchLabel;
using core::UnixMillisNow;
using core::ValidateId;
using core::ValidateSkillName;

using ::testing::HasSubstr;
using ::testing::StartsWith;

using testing::ExpectBitEqual;
using testing::ExpectModelsBitEqual;
using testing::MakeComponentOneUnstable;
using testing::MessageOf;
using testing::RandomMatrix;
using testing::RandomPqlfParameters;
using testing::SmallQlfParameters;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------------------------------------
// Fixtures (fixed seeds).

// A P-QLF-stable model (model_fixtures.hpp) with wire metadata in every field (notes are not on
// the wire).
core::ModelFile RandomPqlfModel(int m, int k_count, std::uint64_t seed) {
  core::ModelFile model;
  model.params = RandomPqlfParameters(m, k_count, seed);
  core::ModelMetadata& md = model.metadata;
  md.skill = "pick-and-place.v2";
  md.version = 7;
  md.parent_version = 6;
  md.created_at_unix_ms = 1700000000123;
  md.method = core::ClusterMethod::kPcgmm;
  md.variant = core::StabilityVariant::kO3;
  md.seed = std::numeric_limits<std::uint64_t>::max();
  md.n_points = 1234;
  md.n_points_fitted = 9876;
  md.metrics.rmse = 0.1;
  md.metrics.e_dot = 1.0 / 3.0;
  md.metrics.dtwd = 1e-300;
  md.metrics.dtwd_per_sample = 2.0 / 3.0;
  md.metrics.fit_time_s = 2.5;
  md.metrics.converged_fraction = 1.0;
  md.metrics.max_final_distance = 4.9e-324;  // the smallest denormal
  return model;
}

// M = 2, K = 2, x* = (1.5, -0.25); A_0 and A_1 are not symmetric, so the layout shows
// (model_fixtures.hpp), and the second mean is (2, 3).
core::ModelFile SmallQlfModel() {
  core::ModelFile model;
  model.params = SmallQlfParameters();
  model.params.mixture.means[1] = Eigen::Vector2d(2.0, 3.0);
  model.metadata.skill = "small";
  model.metadata.version = 1;
  model.metadata.created_at_unix_ms = 1700000000000;
  model.metadata.variant = core::StabilityVariant::kO1;
  model.metadata.method = core::ClusterMethod::kEm;
  return model;
}

// Component 1's A_1 + A_1^T has eigenvalues 0.62 and -2: unstable.
core::ModelFile UnstableModel() {
  core::ModelFile model = SmallQlfModel();
  MakeComponentOneUnstable(model.params);
  return model;
}

// Two trajectories in M = 3 whose values use all the bits, signed zeros and denormals included.
// With extremes = false, positions stay small enough for finite differences.
core::DemonstrationBatch RandomBatch(std::uint64_t seed, bool extremes = true) {
  std::mt19937_64 rng(seed);
  std::vector<core::Trajectory> trajectories;
  for (int i = 0; i < 2; ++i) {
    core::Trajectory t;
    t.id = 4 + 5 * i;
    const int n = 6 + 3 * i;
    t.time.resize(n);
    double now = -0.5;
    std::uniform_real_distribution<double> step(1e-3, 0.1);
    for (int s = 0; s < n; ++s) t.time(s) = (now += step(rng));
    t.position = RandomMatrix(3, n, rng);
    t.velocity = RandomMatrix(3, n, rng);
    trajectories.push_back(std::move(t));
  }
  trajectories[0].position(1, 2) = -0.0;
  trajectories[0].velocity(2, 0) = 4.9e-324;
  if (extremes) trajectories[1].position(0, 7) = 1e308;
  core::DemonstrationBatch batch;
  batch.skill = "wipe_table";
  // The largest epoch the wire accepts (the store's keys are signed 64-bit).
  batch.id = {"robot-7/arm:left",
              static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()), 42};
  batch.demonstrations = core::Demonstrations(std::move(trajectories));
  return batch;
}

// ---------------------------------------------------------------------------------------------
// Editable wire messages: every string and sequence lives in a std::string / std::vector and the
// message borrows them (sequence.hpp), so a test can break any field.

std::vector<double> Values(const dds_sequence_double& seq) {
  const auto span = AsSpan(seq);
  return {span.begin(), span.end()};
}

std::optional<double> OptionalValue(const double* p) {
  return p == nullptr ? std::nullopt : std::optional<double>(*p);
}

struct WireModel {
  explicit WireModel(const attractor_msg_Model& m)
      : scalars(m),
        frame_id(AsStringView(m.header.frame_id)),
        skill(AsStringView(m.skill)),
        layout(AsStringView(m.layout)),
        variant(AsStringView(m.variant)),
        clustering(AsStringView(m.clustering)),
        attractor(Values(m.attractor)),
        priors(Values(m.priors)),
        means(Values(m.means)),
        covariances(Values(m.covariances)),
        a(Values(m.A)),
        b(Values(m.b)),
        p(Values(m.P)),
        rmse(OptionalValue(m.metrics.rmse)),
        e_dot(OptionalValue(m.metrics.e_dot)),
        dtwd(OptionalValue(m.metrics.dtwd)),
        fit_time_s(OptionalValue(m.metrics.fit_time_s)),
        converged_fraction(OptionalValue(m.metrics.converged_fraction)),
        max_final_distance(OptionalValue(m.metrics.max_final_distance)) {}

  attractor_msg_Model View() {
    attractor_msg_Model m = scalars;
    m.header.frame_id = BorrowString(frame_id);
    m.skill = BorrowString(skill);
    m.layout = null_layout ? nullptr : BorrowString(layout);
    m.variant = BorrowString(variant);
    m.clustering = BorrowString(clustering);
    m.attractor = BorrowSequence<dds_sequence_double>(attractor);
    m.priors = BorrowSequence<dds_sequence_double>(priors);
    m.means = BorrowSequence<dds_sequence_double>(means);
    m.covariances = BorrowSequence<dds_sequence_double>(covariances);
    m.A = BorrowSequence<dds_sequence_double>(a);
    m.b = BorrowSequence<dds_sequence_double>(b);
    m.P = BorrowSequence<dds_sequence_double>(p);
    const auto ptr = [](std::optional<double>& v) { return v ? &*v : nullptr; };
    m.metrics.rmse = ptr(rmse);
    m.metrics.e_dot = ptr(e_dot);
    m.metrics.dtwd = ptr(dtwd);
    m.metrics.fit_time_s = ptr(fit_time_s);
    m.metrics.converged_fraction = ptr(converged_fraction);
    m.metrics.max_final_distance = ptr(max_final_distance);
    return m;
  }

  attractor_msg_Model scalars;  // numbers only; its pointers are replaced by View()
  std::string frame_id, skill, layout, variant, clustering;
  bool null_layout = false;
  std::vector<double> attractor, priors, means, covariances, a, b, p;
  std::optional<double> rmse, e_dot, dtwd, fit_time_s, converged_fraction, max_final_distance;
};

struct WireTrajectory {
  int id = 0;
  std::vector<double> time, positions, velocities;
};

struct WireBatch {
  explicit WireBatch(const attractor_msg_DemonstrationBatch& m)
      : scalars(m),
        frame_id(AsStringView(m.header.frame_id)),
        skill(AsStringView(m.skill)),
        robot(AsStringView(m.robot)) {
    for (const auto& t : AsSpan(m.trajectories)) {
      trajectories.push_back({t.id, Values(t.time), Values(t.positions), Values(t.velocities)});
    }
  }

  attractor_msg_DemonstrationBatch View() {
    attractor_msg_DemonstrationBatch m = scalars;
    m.header.frame_id = BorrowString(frame_id);
    m.skill = BorrowString(skill);
    m.robot = BorrowString(robot);
    views.clear();
    for (const WireTrajectory& t : trajectories) {
      attractor_msg_Trajectory w{};
      w.id = t.id;
      w.time = BorrowSequence<dds_sequence_double>(t.time);
      w.positions = BorrowSequence<dds_sequence_double>(t.positions);
      w.velocities = BorrowSequence<dds_sequence_double>(t.velocities);
      views.push_back(w);
    }
    m.trajectories = BorrowSequence<dds_sequence_attractor_msg_Trajectory>(std::span(views));
    return m;
  }

  attractor_msg_DemonstrationBatch scalars;
  std::string frame_id, skill, robot;
  std::vector<WireTrajectory> trajectories;
  std::vector<attractor_msg_Trajectory> views;
};

// A small valid batch on the wire: M = 2, trajectory 3 (T = 3, velocities given) and
// trajectory 9 (T = 2, velocities to derive).
WireBatch SmallWireBatch() {
  std::vector<core::Trajectory> trajectories(2);
  trajectories[0].id = 3;
  trajectories[0].time = Eigen::Vector3d(0.0, 0.1, 0.2);
  trajectories[0].position.resize(2, 3);
  trajectories[0].position << 1, 3, 5, 2, 4, 6;
  trajectories[0].velocity = 10 * trajectories[0].position;
  trajectories[1].id = 9;
  trajectories[1].time = Eigen::Vector2d(0.0, 0.5);
  trajectories[1].position.resize(2, 2);
  trajectories[1].position << -1.5, 1e-300, 2.25, -7.0;
  trajectories[1].velocity = core::DeriveVelocities(trajectories[1].position, trajectories[1].time);
  core::DemonstrationBatch batch;
  batch.skill = "reach";
  batch.id = {"robot-7", 5, 1};
  batch.demonstrations = core::Demonstrations(std::move(trajectories));
  const auto message = ToWire(batch);
  WireBatch wire(message.get());
  wire.trajectories[1].velocities.clear();
  return wire;
}

// ---------------------------------------------------------------------------------------------
// Times and names.

TEST(ConvertTimeTest, WireTimesRoundTripMilliseconds) {
  const attractor_msg_Time t = ToWireTime(1700000000123);
  EXPECT_EQ(t.sec, 1700000000);
  EXPECT_EQ(t.nanosec, 123000000u);
  EXPECT_EQ(FromWireTime(t), 1700000000123);
  const attractor_msg_Time before = ToWireTime(-1);  // 1969-12-31T23:59:59.999Z
  EXPECT_EQ(before.sec, -1);
  EXPECT_EQ(before.nanosec, 999000000u);
  EXPECT_EQ(FromWireTime(before), -1);
  EXPECT_EQ(FromWireTime(ToWireTime(0)), 0);

  const std::int64_t before_ms = UnixMillisNow();
  const attractor_msg_Time now = WireNow();
  const std::int64_t after_ms = UnixMillisNow();
  EXPECT_LE(before_ms, FromWireTime(now));
  EXPECT_LE(FromWireTime(now), after_ms);
  EXPECT_LT(now.nanosec, 1000000000u);
}

TEST(ConvertNameTest, SkillNamesAndIdsAreCheckedNamingTheField) {
  EXPECT_NO_THROW(ValidateSkillName("Reach_2.v-1"));
  EXPECT_NO_THROW(ValidateSkillName(std::string(64, 'a')));
  EXPECT_NO_THROW(ValidateId("robot-7/arm:left", "robot"));
  EXPECT_NO_THROW(ValidateId(std::string(128, 'r'), "robot"));

  EXPECT_EQ(MessageOf<core::InvalidArgument>([] { ValidateSkillName(""); }),
            "skill = \"\": must have 1..64 characters (has 0)");
  EXPECT_THAT(MessageOf<core::InvalidArgument>([] { ValidateSkillName(std::string(65, 'a')); }),
              HasSubstr("must have 1..64 characters (has 65)"));
  EXPECT_EQ(MessageOf<core::InvalidArgument>([] { ValidateSkillName("a/b", "options.skill"); }),
            "options.skill = \"a/b\": must use only the characters [A-Za-z0-9_.-]");
  EXPECT_THAT(MessageOf<core::InvalidArgument>([] { ValidateSkillName(std::string(100, 'x')); }),
              HasSubstr("...\""));  // long values are shortened in the message
  EXPECT_EQ(MessageOf<core::InvalidArgument>([] { ValidateId("", "requester"); }),
            "requester = \"\": must have 1..128 characters (has 0)");
  EXPECT_THAT(MessageOf<core::InvalidArgument>([] { ValidateId(std::string(129, 'r'), "robot"); }),
              HasSubstr("must have 1..128 characters (has 129)"));
  EXPECT_EQ(MessageOf<core::InvalidArgument>([] { ValidateId("my robot", "robot"); }),
            "robot = \"my robot\": must use only printable ASCII characters without spaces");
  EXPECT_THAT(MessageOf<core::InvalidArgument>([] { ValidateId("r\x7f", "robot"); }),
              HasSubstr("printable ASCII"));
}

TEST(ConvertNameTest, BatchLabelNamesSkillAndId) {
  EXPECT_EQ(BatchLabel("reach", "robot-7", 5, 12), "reach robot-7/5/12");
}

// ---------------------------------------------------------------------------------------------
// Models: round trips and layout.

TEST(ConvertModelTest, RoundTripIsBitExact) {
  for (const auto& [m, k, seed] :
       {std::tuple{3, 4, 1u}, std::tuple{1, 1, 2u}, std::tuple{6, 9, 3u}}) {
    SCOPED_TRACE("M = " + std::to_string(m) + ", K = " + std::to_string(k));
    const core::ModelFile model = RandomPqlfModel(m, k, seed);
    const Message<attractor_msg_Model> wire = ToWire(model, "base_link");
    EXPECT_EQ(View(wire->header.frame_id), "base_link");
    EXPECT_EQ(View(wire->skill), model.metadata.skill);
    EXPECT_EQ(View(wire->layout), "row-major");
    EXPECT_EQ(wire->dim, static_cast<std::uint32_t>(m));
    EXPECT_EQ(wire->num_components, static_cast<std::uint32_t>(k));
    EXPECT_EQ(wire->lyapunov_type, attractor_msg_LYAPUNOV_TYPE_PQLF);
    EXPECT_EQ(View(wire->variant), "O3");
    EXPECT_EQ(View(wire->clustering), "pcgmm");
    const core::ModelFile back = FromWire(wire.get());
    ExpectModelsBitEqual(model, back);
  }
}

TEST(ConvertModelTest, WireLayoutIsRowMajorAsTheIdlStates) {
  const core::ModelFile model = SmallQlfModel();
  const Message<attractor_msg_Model> wire = ToWire(model);
  using ::testing::ElementsAre;
  EXPECT_THAT(Values(wire->attractor), ElementsAre(1.5, -0.25));
  EXPECT_THAT(Values(wire->priors), ElementsAre(0.25, 0.75));
  EXPECT_THAT(Values(wire->means), ElementsAre(0.0, 1.0, 2.0, 3.0));
  EXPECT_THAT(Values(wire->covariances), ElementsAre(2.0, 0.5, 0.5, 1.0, 1.0, -0.25, -0.25, 0.5));
  // A_k(r, c) = A[(k * M + r) * M + c]: row 0 of A_0 is (-2, 1).
  EXPECT_THAT(Values(wire->A), ElementsAre(-2.0, 1.0, -1.0, -2.0, -1.0, 0.25, 0.125, -3.0));
  const Eigen::Vector2d b0 = model.params.b[0];
  const Eigen::Vector2d b1 = model.params.b[1];
  EXPECT_THAT(Values(wire->b), ElementsAre(b0(0), b0(1), b1(0), b1(1)));
  EXPECT_THAT(Values(wire->P), ElementsAre(1.0, 0.0, 0.0, 1.0));
  EXPECT_EQ(wire->lyapunov_type, attractor_msg_LYAPUNOV_TYPE_QLF);
  EXPECT_EQ(wire->created_at.sec, 1700000000);
  EXPECT_EQ(wire->created_at.nanosec, 0u);
  EXPECT_EQ(View(wire->variant), "O1");
  EXPECT_EQ(View(wire->clustering), "em");
  EXPECT_EQ(wire->metrics.rmse, nullptr);  // absent metrics stay absent
  ExpectModelsBitEqual(model, FromWire(wire.get()));
}

TEST(ConvertModelTest, QlfModelWithoutPCarriesTheIdentity) {
  core::ModelFile model = SmallQlfModel();
  model.params.p.resize(0, 0);
  model.metadata.variant.reset();
  model.metadata.method.reset();
  const Message<attractor_msg_Model> wire = ToWire(model);
  EXPECT_THAT(Values(wire->P), ::testing::ElementsAre(1.0, 0.0, 0.0, 1.0));
  EXPECT_EQ(View(wire->variant), "");
  EXPECT_EQ(View(wire->clustering), "");
  const core::ModelFile back = FromWire(wire.get());
  ExpectBitEqual(back.params.p, Eigen::MatrixXd::Identity(2, 2), "p");
  EXPECT_FALSE(back.metadata.variant.has_value());
  EXPECT_FALSE(back.metadata.method.has_value());
}

TEST(ConvertModelTest, UnstableModelGoesOutButIsRejectedUnlessStabilityIsWaived) {
  const core::ModelFile model = UnstableModel();
  const Message<attractor_msg_Model> wire = ToWire(model);  // stability is not ToWire's rule
  const std::string message = MessageOf<core::DataError>([&] { FromWire(wire.get()); });
  EXPECT_THAT(message, StartsWith("attractor_models sample: model is not stable: component 1"));
  EXPECT_THAT(message, HasSubstr("lambda_max(A_k + A_k^T) <= -stability_margin"));
  const std::string custom =
      MessageOf<core::DataError>([&] { FromWire(wire.get(), true, "models from daemon-2"); });
  EXPECT_THAT(custom, StartsWith("models from daemon-2: model is not stable"));

  const core::ModelFile back = FromWire(wire.get(), /*require_stable=*/false);
  ExpectModelsBitEqual(model, back);
  EXPECT_FALSE(core::CheckStability(back.params).stable);
}

TEST(ConvertModelTest, ToWireRejectsAnInvalidModel) {
  core::ModelFile model = SmallQlfModel();
  model.params.mixture.priors = Eigen::Vector2d(0.5, 0.6);
  EXPECT_THAT(MessageOf<core::InvalidArgument>([&] { ToWire(model); }),
              ::testing::AllOf(StartsWith("ToWire: model: "), HasSubstr("priors sum to 1.1")));
  model = SmallQlfModel();
  model.params.a.pop_back();
  EXPECT_THAT(MessageOf<core::InvalidArgument>([&] { ToWire(model); }),
              HasSubstr("a has 1 matrices, expected K = 2"));
}

struct ModelCase {
  std::string name;
  std::function<void(WireModel&)> mutate;
  std::string expected;         // a substring of the message
  bool stability_rule = false;  // part of the stability check (waived by require_stable = false)
};

TEST(ConvertModelTest, FromWireRejectsEveryBrokenRuleNamingFieldValueAndRule) {
  const Message<attractor_msg_Model> valid = ToWire(SmallQlfModel());
  const std::vector<ModelCase> cases = {
      {"layout", [](WireModel& w) { w.layout = "column-major"; },
       "layout = \"column-major\": must be \"row-major\""},
      {"null layout", [](WireModel& w) { w.null_layout = true; },
       "layout = \"\": must be \"row-major\""},
      {"dim 0", [](WireModel& w) { w.scalars.dim = 0; }, "dim = 0: must be in [1, 1024]"},
      {"dim huge", [](WireModel& w) { w.scalars.dim = 1025; }, "dim = 1025: must be in [1, 1024]"},
      {"dim inconsistent", [](WireModel& w) { w.scalars.dim = 3; },
       "attractor has 2 values, expected 3 (M = dim)"},
      {"K 0", [](WireModel& w) { w.scalars.num_components = 0; },
       "num_components = 0: must be in [1, 100000]"},
      {"K huge", [](WireModel& w) { w.scalars.num_components = 100001; },
       "num_components = 100001: must be in [1, 100000]"},
      {"attractor length", [](WireModel& w) { w.attractor.pop_back(); },
       "attractor has 1 values, expected 2 (M = dim)"},
      {"priors length", [](WireModel& w) { w.priors.push_back(0.0); },
       "priors has 3 values, expected 2 (K = num_components)"},
      {"means length", [](WireModel& w) { w.means.pop_back(); },
       "means has 3 values, expected 4 (K x M)"},
      {"covariances length", [](WireModel& w) { w.covariances.pop_back(); },
       "covariances has 7 values, expected 8 (K stacked M x M)"},
      {"A length", [](WireModel& w) { w.a.push_back(0.0); },
       "A has 9 values, expected 8 (K stacked M x M)"},
      {"b length", [](WireModel& w) { w.b.pop_back(); }, "b has 3 values, expected 4 (K x M)"},
      {"P length", [](WireModel& w) { w.p.clear(); }, "P has 0 values, expected 4 (M x M)"},
      {"lyapunov type",
       [](WireModel& w) { w.scalars.lyapunov_type = static_cast<attractor_msg_LyapunovType>(7); },
       "lyapunov_type = 7: must be LYAPUNOV_TYPE_QLF or LYAPUNOV_TYPE_PQLF"},
      {"margin negative", [](WireModel& w) { w.scalars.stability_margin = -1.0; },
       "stability_margin = -1: must be finite and >= 0"},
      {"margin NaN", [](WireModel& w) { w.scalars.stability_margin = kNaN; },
       "stability_margin = nan: must be finite and >= 0"},
      {"attractor NaN", [](WireModel& w) { w.attractor[1] = kNaN; },
       "attractor[1] = nan: must be finite"},
      {"prior inf", [](WireModel& w) { w.priors[0] = kInf; }, "priors[0] = inf: must be finite"},
      {"mean NaN", [](WireModel& w) { w.means[3] = kNaN; }, "means[3] = nan: must be finite"},
      {"covariance -inf", [](WireModel& w) { w.covariances[5] = -kInf; },
       "covariances[5] = -inf: must be finite"},
      {"A NaN", [](WireModel& w) { w.a[2] = kNaN; }, "A[2] = nan: must be finite"},
      {"b NaN", [](WireModel& w) { w.b[0] = kNaN; }, "b[0] = nan: must be finite"},
      {"P NaN", [](WireModel& w) { w.p[3] = kNaN; }, "P[3] = nan: must be finite"},
      {"priors sum",
       [](WireModel& w) {
         w.priors = {0.5, 0.6};
       },
       "Mixture.priors sum to 1.1: must sum to 1 within 1e-9"},
      {"prior negative",
       [](WireModel& w) {
         w.priors = {1.25, -0.25};
       },
       "Mixture.priors[1] = -0.25: must be > 0"},
      {"covariance asymmetric", [](WireModel& w) { w.covariances[1] = 0.9; },
       "Mixture.covariances[0] is not symmetric"},
      {"covariance indefinite",
       [](WireModel& w) {
         w.covariances[0] = 1.0;
         w.covariances[1] = w.covariances[2] = 2.0;
         w.covariances[3] = 1.0;
       },
       "Mixture.covariances[0] is not positive definite"},
      {"QLF with P not identity",
       [](WireModel& w) {
         w.p = {2.0, 0.0, 0.0, 2.0};
       },
       "LpvDsParameters.p must be the identity (or empty) for lyapunov = qlf"},
      {"PQLF with P indefinite",
       [](WireModel& w) {
         w.scalars.lyapunov_type = attractor_msg_LYAPUNOV_TYPE_PQLF;
         w.p = {1.0, 2.0, 2.0, 1.0};
       },
       "LpvDsParameters.p is not positive definite"},
      {"off equilibrium", [](WireModel& w) { w.b[0] += 1.0; }, "do not have x* as equilibrium",
       true},
      {"unknown variant", [](WireModel& w) { w.variant = "O9"; }, "stability variant \"O9\""},
      {"unknown clustering", [](WireModel& w) { w.clustering = "kmeans"; },
       "clustering method 'kmeans'"},
      {"metric NaN", [](WireModel& w) { w.rmse = kNaN; }, "metrics.rmse"},
  };
  for (const ModelCase& c : cases) {
    SCOPED_TRACE(c.name);
    WireModel wire(valid.get());
    c.mutate(wire);
    const attractor_msg_Model msg = wire.View();
    const std::string message = MessageOf<core::DataError>([&] { FromWire(msg); });
    EXPECT_THAT(message, StartsWith("attractor_models sample: "));
    EXPECT_THAT(message, HasSubstr(c.expected));
    // Unless the rule broken is part of stability, waiving stability does not help.
    if (c.stability_rule) {
      EXPECT_NO_THROW(FromWire(msg, false));
    } else {
      EXPECT_THAT(MessageOf<core::DataError>([&] { FromWire(msg, false); }), HasSubstr(c.expected));
    }
  }
  // The unmodified copy is valid: the rejections above come from the mutations alone.
  WireModel wire(valid.get());
  EXPECT_NO_THROW(FromWire(wire.View()));
}

// ---------------------------------------------------------------------------------------------
// Batches: round trips and layout.

void ExpectBatchesBitEqual(const core::DemonstrationBatch& a, const core::DemonstrationBatch& b) {
  EXPECT_EQ(a.skill, b.skill);
  EXPECT_EQ(a.id, b.id);
  ASSERT_EQ(a.demonstrations.size(), b.demonstrations.size());
  EXPECT_EQ(a.demonstrations.dim(), b.demonstrations.dim());
  for (int i = 0; i < a.demonstrations.size(); ++i) {
    const std::string what = "trajectory " + std::to_string(i);
    EXPECT_EQ(a.demonstrations[i].id, b.demonstrations[i].id) << what;
    ExpectBitEqual(a.demonstrations[i].time, b.demonstrations[i].time, what + " time");
    ExpectBitEqual(a.demonstrations[i].position, b.demonstrations[i].position, what + " position");
    ExpectBitEqual(a.demonstrations[i].velocity, b.demonstrations[i].velocity, what + " velocity");
  }
}

TEST(ConvertBatchTest, RoundTripIsBitExactAndPositionsAreRowMajorSamples) {
  const core::DemonstrationBatch batch = RandomBatch(11);
  const std::int64_t before_ms = UnixMillisNow();
  const Message<attractor_msg_DemonstrationBatch> wire = ToWire(batch, true, "table");
  EXPECT_GE(FromWireTime(wire->header.stamp), before_ms);  // stamped now
  EXPECT_EQ(View(wire->header.frame_id), "table");
  EXPECT_EQ(View(wire->skill), "wipe_table");
  EXPECT_EQ(View(wire->robot), "robot-7/arm:left");
  EXPECT_EQ(wire->epoch, static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()));
  EXPECT_EQ(wire->sequence_number, 42u);
  EXPECT_EQ(wire->dim, 3u);
  ASSERT_EQ(wire->trajectories._length, 2u);
  // Sample t of trajectory 1 is positions[t * M, t * M + M).
  const attractor_msg_Trajectory& w1 = wire->trajectories._buffer[1];
  const core::Trajectory& t1 = batch.demonstrations[1];
  EXPECT_EQ(w1.id, 9);
  ASSERT_EQ(w1.positions._length, 27u);
  for (int t = 0; t < t1.size(); ++t) {
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(w1.positions._buffer[t * 3 + i], t1.position(i, t));
      EXPECT_EQ(w1.velocities._buffer[t * 3 + i], t1.velocity(i, t));
    }
  }
  ExpectBatchesBitEqual(batch, FromWire(wire.get()));
}

TEST(ConvertBatchTest, EmptyVelocitiesAreDerivedFromPositionsAndTime) {
  const core::DemonstrationBatch batch = RandomBatch(12, /*extremes=*/false);
  const Message<attractor_msg_DemonstrationBatch> wire = ToWire(batch, /*with_velocities=*/false);
  for (const auto& t : AsSpan(wire->trajectories)) EXPECT_EQ(t.velocities._length, 0u);
  const core::DemonstrationBatch back = FromWire(wire.get());
  for (int i = 0; i < back.demonstrations.size(); ++i) {
    const core::Trajectory& t = batch.demonstrations[i];
    ExpectBitEqual(back.demonstrations[i].position, t.position, "position");
    ExpectBitEqual(back.demonstrations[i].velocity, core::DeriveVelocities(t.position, t.time),
                   "derived velocity");
  }
}

TEST(ConvertBatchTest, ToWireRejectsBadNamesAndAnEmptyBatch) {
  core::DemonstrationBatch batch = RandomBatch(13);
  batch.skill = "pick place";
  EXPECT_EQ(MessageOf<core::InvalidArgument>([&] { ToWire(batch); }),
            "skill = \"pick place\": must use only the characters [A-Za-z0-9_.-]");
  batch = RandomBatch(13);
  batch.id.robot = "";
  EXPECT_EQ(MessageOf<core::InvalidArgument>([&] { ToWire(batch); }),
            "robot = \"\": must have 1..128 characters (has 0)");
  batch = RandomBatch(13);
  batch.demonstrations = core::Demonstrations();
  EXPECT_THAT(MessageOf<core::InvalidArgument>([&] { ToWire(batch); }),
              HasSubstr("batch wipe_table has no trajectories: must have >= 1"));
}

struct BatchCase {
  std::string name;
  std::function<void(WireBatch&, BatchLimits&)> mutate;
  std::string expected;  // the message, or a substring of it
};

TEST(ConvertBatchTest, FromWireRejectsEveryBrokenRuleNamingFieldValueAndRule) {
  const std::vector<BatchCase> cases = {
      {"epoch beyond the store's keys",
       [](WireBatch& w, BatchLimits&) {
         w.scalars.epoch = std::numeric_limits<std::uint64_t>::max();
       },
       "epoch = 18446744073709551615: must be <= 9223372036854775807"},
      {"sequence beyond the store's keys",
       [](WireBatch& w, BatchLimits&) { w.scalars.sequence_number = 9223372036854775808ull; },
       "sequence_number = 9223372036854775808: must be <= 9223372036854775807"},
      {"empty skill", [](WireBatch& w, BatchLimits&) { w.skill = ""; },
       "skill = \"\": must have 1..64 characters (has 0)"},
      {"long skill", [](WireBatch& w, BatchLimits&) { w.skill = std::string(65, 's'); },
       "must have 1..64 characters (has 65)"},
      {"skill characters", [](WireBatch& w, BatchLimits&) { w.skill = "a/b"; },
       "skill = \"a/b\": must use only the characters [A-Za-z0-9_.-]"},
      {"empty robot", [](WireBatch& w, BatchLimits&) { w.robot = ""; },
       "robot = \"\": must have 1..128 characters (has 0)"},
      {"long robot", [](WireBatch& w, BatchLimits&) { w.robot = std::string(129, 'r'); },
       "must have 1..128 characters (has 129)"},
      {"robot with space", [](WireBatch& w, BatchLimits&) { w.robot = "robot 7"; },
       "robot = \"robot 7\": must use only printable ASCII characters without spaces"},
      {"dim 0", [](WireBatch& w, BatchLimits&) { w.scalars.dim = 0; },
       "dim = 0: must be in [1, 32] (limits.max_dim)"},
      {"dim above limit", [](WireBatch&, BatchLimits& l) { l.max_dim = 1; },
       "dim = 2: must be in [1, 1] (limits.max_dim)"},
      {"no trajectories", [](WireBatch& w, BatchLimits&) { w.trajectories.clear(); },
       "trajectories: the batch has none, must have >= 1"},
      {"too many trajectories", [](WireBatch&, BatchLimits& l) { l.max_trajectories = 1; },
       "trajectories has 2 entries: must be <= 1 (limits.max_trajectories)"},
      {"too few samples",
       [](WireBatch& w, BatchLimits&) {
         w.trajectories[1].time.pop_back();
         w.trajectories[1].positions.resize(2);
       },
       "trajectories[1].time has 1 samples: must have >= 2 (limits.min_samples)"},
      {"min samples raised", [](WireBatch&, BatchLimits& l) { l.min_samples = 3; },
       "trajectories[1].time has 2 samples: must have >= 3 (limits.min_samples)"},
      {"too many samples", [](WireBatch&, BatchLimits& l) { l.max_samples_per_trajectory = 2; },
       "trajectories[0].time has 3 samples: must have <= 2 (limits.max_samples_per_trajectory)"},
      {"too many in total", [](WireBatch&, BatchLimits& l) { l.max_total_samples = 4; },
       "trajectories: more than 4 samples in the batch (limits.max_total_samples)"},
      {"positions length",
       [](WireBatch& w, BatchLimits&) { w.trajectories[0].positions.pop_back(); },
       "trajectories[0].positions has 5 values, expected 6 (T x M = 3 x 2, row-major)"},
      {"velocities length",
       [](WireBatch& w, BatchLimits&) { w.trajectories[0].velocities.resize(4); },
       "trajectories[0].velocities has 4 values, expected 0 (derive) or T x M = 6"},
      {"repeated id", [](WireBatch& w, BatchLimits&) { w.trajectories[1].id = 3; },
       "trajectories[1].id = 3: must be distinct within the batch (repeated)"},
      {"time NaN", [](WireBatch& w, BatchLimits&) { w.trajectories[0].time[1] = kNaN; },
       "trajectories[0].time[1] = nan: must be finite"},
      {"time repeated", [](WireBatch& w, BatchLimits&) { w.trajectories[0].time[2] = 0.1; },
       "trajectories[0].time[2] = 0.1: must be > time[1] = 0.1 (strictly increasing)"},
      {"time decreasing", [](WireBatch& w, BatchLimits&) { w.trajectories[1].time[1] = -0.5; },
       "trajectories[1].time[1] = -0.5: must be > time[0] = 0 (strictly increasing)"},
      {"position inf", [](WireBatch& w, BatchLimits&) { w.trajectories[1].positions[2] = kInf; },
       "trajectories[1].positions[2] = inf: must be finite"},
      {"velocity NaN", [](WireBatch& w, BatchLimits&) { w.trajectories[0].velocities[5] = kNaN; },
       "trajectories[0].velocities[5] = nan: must be finite"},
      {"derived velocity overflows",
       [](WireBatch& w, BatchLimits&) {
         w.trajectories[1].positions[0] = -1e308;  // x at t = 0
         w.trajectories[1].positions[2] = 1e308;   // x at t = 0.5: (2e308) / 0.5 = inf
       },
       "trajectory 1 (id 9): velocity(0, 0) = inf: must be finite"},
      {"limits max_dim", [](WireBatch&, BatchLimits& l) { l.max_dim = 0; },
       "BatchLimits.max_dim = 0: must be >= 1"},
      {"limits max_trajectories", [](WireBatch&, BatchLimits& l) { l.max_trajectories = 0; },
       "BatchLimits.max_trajectories = 0: must be >= 1"},
      {"limits min_samples", [](WireBatch&, BatchLimits& l) { l.min_samples = 1; },
       "BatchLimits.min_samples = 1: must be >= 2"},
      {"limits max_samples_per_trajectory",
       [](WireBatch&, BatchLimits& l) { l.max_samples_per_trajectory = 1; },
       "BatchLimits.max_samples_per_trajectory = 1: must be >= min_samples = 2"},
      {"limits max_total_samples", [](WireBatch&, BatchLimits& l) { l.max_total_samples = 0; },
       "BatchLimits.max_total_samples = 0: must be >= 1"},
  };
  for (const BatchCase& c : cases) {
    SCOPED_TRACE(c.name);
    WireBatch wire = SmallWireBatch();
    BatchLimits limits;
    c.mutate(wire, limits);
    const attractor_msg_DemonstrationBatch msg = wire.View();
    EXPECT_THAT(MessageOf<core::InvalidArgument>([&] { FromWire(msg, limits); }),
                HasSubstr(c.expected));
  }
  // The unmodified batch is valid, and trajectory 9's velocities are derived.
  WireBatch wire = SmallWireBatch();
  const core::DemonstrationBatch batch = FromWire(wire.View());
  EXPECT_EQ(batch.skill, "reach");
  EXPECT_EQ(batch.id, (core::BatchId{"robot-7", 5, 1}));
  ASSERT_EQ(batch.demonstrations.size(), 2);
  ExpectBitEqual(
      batch.demonstrations[1].velocity,
      core::DeriveVelocities(batch.demonstrations[1].position, batch.demonstrations[1].time),
      "derived");
  Eigen::MatrixXd expected(2, 3);
  expected << 1, 3, 5, 2, 4, 6;  // wire [1, 2, 3, 4, 5, 6] row-major T x M = 3 x 2
  EXPECT_EQ(wire.trajectories[0].positions, (std::vector<double>{1, 2, 3, 4, 5, 6}));
  ExpectBitEqual(batch.demonstrations[0].position, expected, "position");
}

TEST(ConvertBatchTest, LimitsAreCheckedFromLengthsBeforeAnyValueIsRead) {
  // A trajectory that claims two million samples with no memory behind it: rejected on its
  // length alone (reading a value would crash).
  WireBatch wire = SmallWireBatch();
  attractor_msg_DemonstrationBatch msg = wire.View();
  wire.views[0].time._length = 2'000'000;
  wire.views[0].time._buffer = nullptr;
  wire.views[0].positions._buffer = nullptr;
  msg.trajectories._buffer = wire.views.data();
  EXPECT_EQ(MessageOf<core::InvalidArgument>([&] { FromWire(msg); }),
            "trajectories[0].time has 2000000 samples: must have <= 1000000 "
            "(limits.max_samples_per_trajectory)");
  // Over the total with valid lengths per trajectory, before the values (a NaN) are looked at.
  WireBatch nan = SmallWireBatch();
  nan.trajectories[1].time[0] = kNaN;
  BatchLimits limits;
  limits.max_total_samples = 4;
  const attractor_msg_DemonstrationBatch nan_msg = nan.View();
  EXPECT_THAT(MessageOf<core::InvalidArgument>([&] { FromWire(nan_msg, limits); }),
              HasSubstr("limits.max_total_samples"));
}

}  // namespace
}  // namespace attractor::dds
