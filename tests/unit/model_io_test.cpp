#include "attractor/model/model_io.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"
#include "exception_message.hpp"
#include "model_fixtures.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using json = nlohmann::json;
using testing::ExpectBitEqual;
using testing::ExpectModelsBitEqual;
using testing::MakeComponentOneUnstable;
using testing::MessageOf;
using testing::RandomMatrix;
using testing::RandomPqlfParameters;
using testing::SmallQlfParameters;

// ---------------------------------------------------------------------------------------------
// Fixtures built in code (fixed seeds).

// A random P-QLF model (model_fixtures.hpp) with metadata: JSON escaping and UTF-8 in the skill,
// a two-line note.
ModelFile RandomPqlfModel(int m, int k_count, std::uint64_t seed) {
  ModelFile model;
  model.params = RandomPqlfParameters(m, k_count, seed);
  ModelMetadata& md = model.metadata;
  md.skill = "pick/place \"quoted\" \xc3\xa9";  // JSON escaping and UTF-8.
  md.version = 3;
  md.parent_version = 2;
  md.created_at_unix_ms = 1700000000123;
  md.method = ClusterMethod::kPcgmm;
  md.variant = StabilityVariant::kO3;
  md.seed = std::numeric_limits<std::uint64_t>::max();
  md.n_points = 1234;
  md.n_points_fitted = 9876;
  md.metrics.rmse = 0.1;
  md.metrics.e_dot = 1.0 / 3.0;
  md.metrics.dtwd = 1e-300;
  md.metrics.dtwd_per_sample = 2.0 / 3.0;
  md.metrics.converged_fraction = 1.0;
  md.notes = "line one\nline two";
  return model;
}

// The hand-made QLF model of model_fixtures.hpp: M = 2, K = 2, x* = (1.5, -0.25).
ModelFile SmallQlfModel() {
  ModelFile model;
  model.params = SmallQlfParameters();
  model.metadata.skill = "small";
  return model;
}

// Component 1's A has sym eigenvalues 0.62 and -2: unstable.
ModelFile UnstableModel() {
  ModelFile model = SmallQlfModel();
  MakeComponentOneUnstable(model.params);
  return model;
}

// The message of the DataError `fn` throws; fails the test when it throws nothing or another type.
template <typename Fn>
std::string DataErrorOf(Fn&& fn) {
  return MessageOf<DataError>(std::forward<Fn>(fn));
}

template <typename Fn>
std::string InvalidArgumentOf(Fn&& fn) {
  try {
    fn();
  } catch (const DataError& e) {
    ADD_FAILURE() << "expected InvalidArgument, got DataError: " << e.what();
    return {};
  } catch (const InvalidArgument& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected InvalidArgument, got: " << e.what();
    return {};
  }
  ADD_FAILURE() << "expected InvalidArgument, nothing thrown";
  return {};
}

// A fresh, empty directory for one test's files.
std::filesystem::path TestDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / (std::string("model_io_test.") + info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// The JSON of SmallQlfModel, edited by `edit`, read back.
ModelFile FromEditedJson(const std::function<void(json&)>& edit, const LoadOptions& options = {}) {
  json j = json::parse(ModelToJson(SmallQlfModel()));
  edit(j);
  return ModelFromJson(j.dump(), options, "edited.json");
}

// ---------------------------------------------------------------------------------------------
// Round trips.

TEST(ModelIoTest, BinaryRoundTripIsBitExact) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const ModelFile model = RandomPqlfModel(3, 4, seed);
    const std::string bytes = SerializeModel(model);
    const ModelFile back = ParseModel(bytes);
    ExpectModelsBitEqual(model, back);
    EXPECT_EQ(SerializeModel(back), bytes) << "serialization is deterministic";
  }
}

TEST(ModelIoTest, JsonRoundTripIsBitExact) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const ModelFile model = RandomPqlfModel(3, 4, seed);
    const std::string text = ModelToJson(model);
    const ModelFile back = ModelFromJson(text);
    ExpectModelsBitEqual(model, back);
    EXPECT_EQ(ModelToJson(back), text);
    // JSON and binary carry the same model.
    EXPECT_EQ(SerializeModel(back), SerializeModel(model));
  }
}

TEST(ModelIoTest, ExtremeDoublesSurviveJson) {
  ModelFile model = SmallQlfModel();
  // Subnormal, smallest normal, largest finite, and values needing 17 digits.
  model.params.mixture.means[0] = Eigen::Vector2d(4.9406564584124654e-324, 0.1);
  model.params.mixture.means[1] = Eigen::Vector2d(2.2250738585072014e-308, -1.7976931348623157e308);
  model.params.attractor = Eigen::Vector2d(1.0 / 3.0, 123456789.12345679);
  for (size_t k = 0; k < 2; ++k) model.params.b[k] = -model.params.a[k] * model.params.attractor;
  model.metadata.metrics.fit_time_s = 5e-324;
  ExpectModelsBitEqual(model, ModelFromJson(ModelToJson(model)));
  ExpectModelsBitEqual(model, ParseModel(SerializeModel(model)));
}

TEST(ModelIoTest, FileRoundTripForEveryExtension) {
  const auto dir = TestDir();
  const ModelFile model = RandomPqlfModel(2, 3, 7);
  for (const char* name : {"m.pb", "m.bin", "m.json", "M.JSON", "m.PB"}) {
    const std::string path = (dir / name).string();
    SaveModel(model, path);
    EXPECT_FALSE(std::filesystem::exists(path + ".tmp")) << name;
    ExpectModelsBitEqual(model, LoadModel(path));
  }
  // Binary and JSON files differ and are what Serialize / ToJson return.
  std::ifstream pb_file(dir / "m.pb", std::ios::binary);
  const std::string pb_bytes((std::istreambuf_iterator<char>(pb_file)), {});
  EXPECT_EQ(pb_bytes, SerializeModel(model));
  std::ifstream json_file(dir / "m.json");
  const std::string json_text((std::istreambuf_iterator<char>(json_file)), {});
  EXPECT_EQ(json_text, ModelToJson(model));
  // Saving again replaces the file.
  ModelFile other = model;
  other.metadata.version = 99;
  SaveModel(other, (dir / "m.pb").string());
  EXPECT_EQ(LoadModel((dir / "m.pb").string()).metadata.version, 99u);
}

TEST(ModelIoTest, QlfModelWithEmptyPIsWrittenWithIdentity) {
  ModelFile model = SmallQlfModel();
  model.params.p.resize(0, 0);
  const ModelFile back = ParseModel(SerializeModel(model));
  ExpectBitEqual(back.params.p, Eigen::MatrixXd::Identity(2, 2), "p");
}

TEST(ModelIoTest, UnsetMetadataStaysUnset) {
  const ModelFile model = SmallQlfModel();
  const ModelFile back = ModelFromJson(ModelToJson(model));
  EXPECT_FALSE(back.metadata.method.has_value());
  EXPECT_FALSE(back.metadata.variant.has_value());
  EXPECT_FALSE(back.metadata.metrics.rmse.has_value());
  EXPECT_EQ(back.metadata, model.metadata);
}

TEST(ModelIoTest, NegativeCreationTimeRoundTrips) {
  ModelFile model = SmallQlfModel();
  for (std::int64_t ms : {std::int64_t{-1}, std::int64_t{-1001}, std::int64_t{-62135596800000},
                          std::int64_t{253402300799999}}) {
    model.metadata.created_at_unix_ms = ms;
    EXPECT_EQ(ParseModel(SerializeModel(model)).metadata.created_at_unix_ms, ms);
    EXPECT_EQ(ModelFromJson(ModelToJson(model)).metadata.created_at_unix_ms, ms);
  }
}

// ---------------------------------------------------------------------------------------------
// The JSON is Protobuf's JSON mapping with the .proto field names.

TEST(ModelIoTest, JsonIsProtobufJsonMapping) {
  const ModelFile model = RandomPqlfModel(3, 2, 11);
  const json j = json::parse(ModelToJson(model));
  EXPECT_EQ(j.at("format_version"), 1);
  EXPECT_EQ(j.at("skill"), model.metadata.skill);
  EXPECT_EQ(j.at("version"), "3");  // 64-bit integers are strings in Protobuf JSON.
  EXPECT_EQ(j.at("parent_version"), "2");
  EXPECT_EQ(j.at("created_at"), "2023-11-14T22:13:20.123Z");  // RFC 3339.
  EXPECT_EQ(j.at("dim"), 3);
  EXPECT_EQ(j.at("lyapunov"), "LYAPUNOV_TYPE_PQLF");
  EXPECT_EQ(j.at("stability_margin"), 1e-3);
  EXPECT_EQ(j.at("provenance").at("clustering_method"), "CLUSTERING_METHOD_PCGMM");
  EXPECT_EQ(j.at("provenance").at("variant"), "STABILITY_VARIANT_O3");
  EXPECT_EQ(j.at("provenance").at("seed"), "18446744073709551615");
  EXPECT_EQ(j.at("metrics").at("e_dot"), 1.0 / 3.0);
  EXPECT_FALSE(j.at("metrics").contains("fit_time_s"));  // Unset optional: absent.
  ASSERT_EQ(j.at("mixture").at("components").size(), 2u);
  EXPECT_EQ(j.at("mixture").at("components")[1].at("prior"), model.params.mixture.priors(1));
  // Row-major: data[r * cols + c].
  const json& a1 = j.at("a")[1];
  EXPECT_EQ(a1.at("rows"), 3);
  EXPECT_EQ(a1.at("cols"), 3);
  ASSERT_EQ(a1.at("data").size(), 9u);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(a1.at("data")[static_cast<size_t>(r * 3 + c)].get<double>(),
                model.params.a[1](r, c))
          << r << "," << c;
    }
  }
  EXPECT_EQ(j.at("b").size(), 2u);
  EXPECT_EQ(j.at("p").at("data").size(), 9u);
}

TEST(ModelIoTest, HandWrittenJsonIsAccepted) {
  // A 1-D model written by hand, with Protobuf's lowerCamelCase names, which its parser accepts.
  const std::string text = R"({
    "formatVersion": 1, "dim": 1, "attractor": {"data": [2]},
    "lyapunov": "LYAPUNOV_TYPE_QLF", "stabilityMargin": 0.01,
    "mixture": {"components": [{"prior": 1, "mean": {"data": [0]},
                                "covariance": {"rows": 1, "cols": 1, "data": [4]}}]},
    "a": [{"rows": 1, "cols": 1, "data": [-1]}], "b": [{"data": [2]}],
    "p": {"rows": 1, "cols": 1, "data": [1]},
    "createdAt": "2024-01-02T03:04:05.5Z"})";
  const ModelFile model = ModelFromJson(text);
  EXPECT_EQ(model.params.dim(), 1);
  EXPECT_EQ(model.params.size(), 1);
  EXPECT_EQ(model.params.a[0](0, 0), -1.0);
  EXPECT_EQ(model.params.stability_margin, 0.01);
  EXPECT_EQ(model.metadata.created_at_unix_ms, 1704164645500);
  const LpvDs ds(model.params);
  EXPECT_EQ(ds.Evaluate(Eigen::VectorXd::Constant(1, 3.0))(0), -1.0);
}

// ---------------------------------------------------------------------------------------------
// Rejections: bytes.

TEST(ModelIoTest, EveryTruncationOfBinaryIsRejected) {
  const std::string bytes = SerializeModel(RandomPqlfModel(2, 2, 5));
  for (size_t n = 0; n < bytes.size(); ++n) {
    const std::string msg = DataErrorOf([&] { ParseModel(bytes.substr(0, n), {}, "cut.pb"); });
    EXPECT_THAT(msg, HasSubstr("cut.pb")) << "prefix of " << n << " bytes";
  }
}

TEST(ModelIoTest, TruncatedInsideDataReportsCorruption) {
  const std::string bytes = SerializeModel(SmallQlfModel());
  const std::string msg = DataErrorOf([&] { ParseModel(bytes.substr(0, bytes.size() - 3)); });
  EXPECT_THAT(msg, HasSubstr("<binary model>"));
  EXPECT_THAT(msg, HasSubstr("not a binary Protobuf attractor.v1.LpvDsModel"));
}

TEST(ModelIoTest, GarbageBytesAreRejected) {
  EXPECT_THAT(DataErrorOf([] { ParseModel(std::string(64, '\xff'), {}, "junk.bin"); }),
              HasSubstr("junk.bin: not a binary Protobuf attractor.v1.LpvDsModel"));
  // The JSON text is not binary Protobuf.
  EXPECT_THAT(DataErrorOf([] { ParseModel(ModelToJson(SmallQlfModel())); }),
              HasSubstr("<binary model>"));
  std::mt19937_64 rng(42);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 200; ++trial) {
    std::string junk(static_cast<size_t>(1 + trial), '\0');
    for (char& c : junk) c = static_cast<char>(byte(rng));
    DataErrorOf([&] { ParseModel(junk); });
  }
}

TEST(ModelIoTest, MalformedJsonIsRejected) {
  const std::string text = ModelToJson(SmallQlfModel());
  EXPECT_THAT(DataErrorOf([&] { ModelFromJson(text.substr(0, text.size() / 2), {}, "half.json"); }),
              HasSubstr("half.json: not a Protobuf JSON attractor.v1.LpvDsModel"));
  EXPECT_THAT(DataErrorOf([] { ModelFromJson("not json"); }), HasSubstr("<json model>"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["bogus_field"] = 1; }); }),
              HasSubstr("bogus_field"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["dim"] = -2; }); }),
              HasSubstr("dim"));
}

TEST(ModelIoTest, OversizedInputIsRejected) {
  LoadOptions options;
  options.max_bytes = 16;
  EXPECT_THAT(DataErrorOf([&] { ParseModel(SerializeModel(SmallQlfModel()), options); }),
              HasSubstr("exceeds LoadOptions.max_bytes = 16"));
  options.max_bytes = 0;
  EXPECT_THAT(InvalidArgumentOf([&] { ParseModel("", options); }),
              HasSubstr("LoadOptions.max_bytes = 0: must be in [1, 2147483647]"));
}

// ---------------------------------------------------------------------------------------------
// Rejections: content. Messages name the source and the field.

TEST(ModelIoTest, NewerFormatVersionIsRejected) {
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["format_version"] = 7; }); }),
              HasSubstr("edited.json: format_version 7 is newer than supported 1"));
  // A newer writer's unknown fields do not hide the version.
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["format_version"] = 7;
                  j["future_field"] = {{"x", 1}};
                });
              }),
              HasSubstr("format_version 7 is newer than supported 1"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j.erase("format_version"); }); }),
              HasSubstr("format_version 0 (missing): expected 1"));
}

TEST(ModelIoTest, WrongMatrixSizesAreRejected) {
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["a"][1]["data"].erase(3); }); }),
              HasSubstr("a[1]: rows * cols = 2 * 2 = 4 but data holds 3 values"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["a"][1]["rows"] = 1;
                  j["a"][1]["cols"] = 4;
                });
              }),
              HasSubstr("a[1] is 1 x 4, expected 2 x 2 (M = 2)"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["mixture"]["components"][0]["covariance"]["data"].push_back(0.0);
                });
              }),
              HasSubstr("mixture.components[0].covariance: rows * cols = 2 * 2 = 4 but data "
                        "holds 5 values"));
  EXPECT_THAT(
      DataErrorOf([] {
        FromEditedJson([](json& j) { j["mixture"]["components"][1]["mean"]["data"] = {1}; });
      }),
      HasSubstr("mixture.components[1].mean has 1 entries, expected 2"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["b"].erase(1); }); }),
              HasSubstr("b has 1 vectors, expected K = 2"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["a"].push_back(j["a"][0]); }); }),
              HasSubstr("a has 3 matrices, expected K = 2"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["dim"] = 3; }); }),
              HasSubstr("dim = 3 but attractor has 2 entries"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j.erase("p"); }); }),
              HasSubstr("p is missing"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) { j["mixture"]["components"] = json::array(); });
              }),
              HasSubstr("mixture.components is empty"));
}

TEST(ModelIoTest, NonFiniteValuesAreRejected) {
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["mixture"]["components"][1]["covariance"]["data"][1] = "NaN";
                });
              }),
              HasSubstr("mixture.components[1].covariance (row 0, col 1) = nan: must be finite"));
  EXPECT_THAT(
      DataErrorOf([] { FromEditedJson([](json& j) { j["attractor"]["data"][0] = "Infinity"; }); }),
      HasSubstr("attractor[0] = inf: must be finite"));
  EXPECT_THAT(
      DataErrorOf([] { FromEditedJson([](json& j) { j["metrics"]["rmse"] = "-Infinity"; }); }),
      HasSubstr("metrics.rmse = -inf: must be finite"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) { j["mixture"]["components"][0]["prior"] = "NaN"; });
              }),
              HasSubstr("mixture.components[0].prior = nan: must be finite"));
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["stability_margin"] = -1; }); }),
              HasSubstr("stability_margin = -1: must be finite and >= 0"));
}

TEST(ModelIoTest, PriorsNotSummingToOneAreRejected) {
  const std::string msg = DataErrorOf(
      [] { FromEditedJson([](json& j) { j["mixture"]["components"][0]["prior"] = 0.5; }); });
  EXPECT_THAT(msg, HasSubstr("edited.json"));
  EXPECT_THAT(msg, HasSubstr("priors sum to 1.25: must sum to 1"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["mixture"]["components"][0]["prior"] = 0.0;
                  j["mixture"]["components"][1]["prior"] = 1.0;
                });
              }),
              HasSubstr("priors[0] = 0: must be > 0"));
}

TEST(ModelIoTest, NonSpdMatricesAreRejected) {
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["mixture"]["components"][1]["covariance"]["data"] = {1.0, 2.0, 2.0, 1.0};
                });
              }),
              HasSubstr("covariances[1] is not positive definite"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["mixture"]["components"][0]["covariance"]["data"] = {1.0, 0.5, 0.0, 1.0};
                });
              }),
              HasSubstr("covariances[0] is not symmetric"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) {
                  j["lyapunov"] = "LYAPUNOV_TYPE_PQLF";
                  j["p"]["data"] = {1.0, 0.0, 0.0, -1.0};
                });
              }),
              HasSubstr("p is not positive definite"));
  // A QLF model's P must be the identity.
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) { j["p"]["data"] = {2.0, 0.0, 0.0, 2.0}; });
              }),
              HasSubstr("p must be the identity"));
}

TEST(ModelIoTest, UnknownEnumValuesAreRejected) {
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) { j["lyapunov"] = "LYAPUNOV_TYPE_UNSPECIFIED"; });
              }),
              HasSubstr("lyapunov = 0: must be LYAPUNOV_TYPE_QLF or LYAPUNOV_TYPE_PQLF"));
  // Numeric enum values unknown to this version.
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["provenance"]["variant"] = 9; }); }),
              HasSubstr("provenance.variant = 9: unknown value"));
  EXPECT_THAT(DataErrorOf([] {
                FromEditedJson([](json& j) { j["provenance"]["clustering_method"] = 8; });
              }),
              HasSubstr("provenance.clustering_method = 8: unknown value"));
}

TEST(ModelIoTest, InvalidTimestampIsRejected) {
  EXPECT_THAT(DataErrorOf([] { FromEditedJson([](json& j) { j["created_at"] = "yesterday"; }); }),
              HasSubstr("created_at"));
}

TEST(ModelIoTest, UnstableModelIsRejectedUnlessAllowed) {
  const ModelFile unstable = UnstableModel();
  // Writing does not require stability, so that a failed fit can be kept for inspection.
  const std::string bytes = SerializeModel(unstable);
  const std::string msg = DataErrorOf([&] { ParseModel(bytes, {}, "bad.pb"); });
  EXPECT_THAT(msg, HasSubstr("bad.pb: model is not stable: component 1 max eig 0.62 > -0.001"));
  EXPECT_THAT(msg, HasSubstr("lambda_max(A_k + A_k^T) <= -stability_margin"));
  EXPECT_THAT(msg, Not(HasSubstr("component 0")));
  EXPECT_THAT(msg, Not(HasSubstr("equilibrium")));
  EXPECT_THAT(DataErrorOf([&] { ModelFromJson(ModelToJson(unstable)); }),
              HasSubstr("model is not stable: component 1 max eig 0.62"));

  LoadOptions inspect;
  inspect.require_stable = false;
  const ModelFile back = ParseModel(bytes, inspect);
  ExpectModelsBitEqual(unstable, back);
  const StabilityReport report = CheckStability(back.params);
  EXPECT_FALSE(report.stable);
  EXPECT_NEAR(report.max_eigenvalue[1], 0.62, 1e-12);
  ExpectModelsBitEqual(unstable, ModelFromJson(ModelToJson(unstable), inspect));

  // A P-QLF model is checked against its own rule.
  ModelFile pqlf = RandomPqlfModel(2, 2, 3);
  pqlf.params.a[0] = -pqlf.params.a[0];
  pqlf.params.b[0] = -pqlf.params.a[0] * pqlf.params.attractor;
  EXPECT_THAT(DataErrorOf([&] { ParseModel(SerializeModel(pqlf)); }),
              HasSubstr("lambda_max(A_k^T P + P A_k) <= -stability_margin"));

  // The margin is part of the rule: a QLF model with eigenvalue -4 and -1.96... fails eps = 2.5.
  ModelFile tight = SmallQlfModel();
  tight.params.stability_margin = 2.5;
  EXPECT_THAT(DataErrorOf([&] { ParseModel(SerializeModel(tight)); }),
              HasSubstr("component 1 max eig"));
}

TEST(ModelIoTest, EquilibriumOffAttractorIsRejected) {
  ModelFile model = SmallQlfModel();
  model.params.b[0] += Eigen::Vector2d(0.5, 0.0);
  EXPECT_THAT(DataErrorOf([&] { ParseModel(SerializeModel(model)); }),
              HasSubstr("model is not stable: components 0 do not have x* as equilibrium"));
  // Both rules broken: both reported.
  ModelFile both = UnstableModel();
  both.params.b[0] += Eigen::Vector2d(0.5, 0.0);
  const std::string msg = DataErrorOf([&] { ParseModel(SerializeModel(both)); });
  EXPECT_THAT(msg, HasSubstr("component 1 max eig 0.62 > -0.001"));
  EXPECT_THAT(msg, HasSubstr("components 0 do not have x* as equilibrium"));
}

TEST(ModelIoTest, ValidateModelChecksLikeLoading) {
  ValidateModel(SmallQlfModel());
  EXPECT_THAT(DataErrorOf([] { ValidateModel(UnstableModel(), {}, "candidate"); }),
              HasSubstr("candidate: model is not stable"));
  LoadOptions inspect;
  inspect.require_stable = false;
  ValidateModel(UnstableModel(), inspect);
}

// ---------------------------------------------------------------------------------------------
// Rejections: writing, paths and files.

TEST(ModelIoTest, InvalidModelIsNotWritten) {
  ModelFile model = SmallQlfModel();
  model.params.a.pop_back();
  EXPECT_THAT(InvalidArgumentOf([&] { SerializeModel(model); }),
              HasSubstr("SerializeModel: cannot write an invalid model: a has 1 matrices, "
                        "expected K = 2"));
  model = SmallQlfModel();
  model.params.mixture.covariances[0](1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(InvalidArgumentOf([&] { ModelToJson(model); }),
              HasSubstr("ModelToJson: cannot write an invalid model: "
                        "mixture.components[0].covariance (row 1, col 1) = nan: must be finite"));
  model = SmallQlfModel();
  model.metadata.created_at_unix_ms = std::numeric_limits<std::int64_t>::max();
  EXPECT_THAT(InvalidArgumentOf([&] { ModelToJson(model); }),
              HasSubstr("created_at = 9223372036854775807 ms since 1970: must lie in years "
                        "0001..9999"));
  model = SmallQlfModel();
  model.metadata.metrics.dtwd = std::numeric_limits<double>::infinity();
  EXPECT_THAT(InvalidArgumentOf([&] { SerializeModel(model); }),
              HasSubstr("metrics.dtwd = inf: must be finite"));
  model = SmallQlfModel();
  model.metadata.metrics.dtwd_per_sample = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(InvalidArgumentOf([&] { SerializeModel(model); }),
              HasSubstr("metrics.dtwd_per_sample = nan: must be finite"));

  model = SmallQlfModel();
  model.metadata.skill = "ok\xc3";  // Truncated two-byte sequence.
  EXPECT_THAT(InvalidArgumentOf([&] { SerializeModel(model); }),
              HasSubstr("skill is not valid UTF-8 (bad byte at offset 2)"));
  model.metadata.skill = "ok";
  model.metadata.notes = "\xed\xa0\x80";  // A UTF-16 surrogate.
  EXPECT_THAT(InvalidArgumentOf([&] { SerializeModel(model); }),
              HasSubstr("provenance.notes is not valid UTF-8 (bad byte at offset 0)"));
  model.metadata.notes = "\xf0\x9f\x98\x80 \xe2\x82\xac";  // Emoji and euro sign are fine.
  EXPECT_EQ(ParseModel(SerializeModel(model)).metadata.notes, model.metadata.notes);

  const auto dir = TestDir();
  model.params.a.pop_back();
  const std::string path = (dir / "bad.pb").string();
  EXPECT_THAT(InvalidArgumentOf([&] { SaveModel(model, path); }),
              HasSubstr("SaveModel('" + path + "')"));
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(ModelIoTest, UnknownExtensionIsRejected) {
  const auto dir = TestDir();
  const std::string path = (dir / "model.txt").string();
  const std::string rule = "': use .pb or .bin for binary Protobuf, .json for Protobuf JSON";
  EXPECT_THAT(InvalidArgumentOf([&] { SaveModel(SmallQlfModel(), path); }),
              HasSubstr("path '" + path + "' has extension '.txt" + rule));
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_THAT(InvalidArgumentOf([&] { LoadModel((dir / "model").string()); }),
              HasSubstr("has extension '" + rule));
  EXPECT_THAT(InvalidArgumentOf([] { EncodingForPath("a.pb.gz"); }), HasSubstr("extension '.gz'"));
  EXPECT_EQ(EncodingForPath("x/y.pb"), FileEncoding::kBinary);
  EXPECT_EQ(EncodingForPath("y.BIN"), FileEncoding::kBinary);
  EXPECT_EQ(EncodingForPath("y.json"), FileEncoding::kJson);
}

TEST(ModelIoTest, MissingOrUnreadableFileIsRejected) {
  const auto dir = TestDir();
  const std::string path = (dir / "absent.pb").string();
  try {
    LoadModel(path);
    ADD_FAILURE() << "no exception";
  } catch (const DataError& e) {
    EXPECT_EQ(e.file(), path);
    EXPECT_THAT(e.what(), HasSubstr(path + ": cannot open file"));
  }
  std::filesystem::create_directories(dir / "dir.json");
  EXPECT_THAT(DataErrorOf([&] { LoadModel((dir / "dir.json").string()); }),
              HasSubstr("not a regular file"));
  // Corrupt content names the file.
  {
    std::ofstream out(dir / "corrupt.pb", std::ios::binary);
    out << "\x0a\xff\xff\xff";
  }
  EXPECT_THAT(DataErrorOf([&] { LoadModel((dir / "corrupt.pb").string()); }),
              HasSubstr((dir / "corrupt.pb").string() + ": not a binary Protobuf"));
  // A directory that does not exist cannot be written to.
  try {
    SaveModel(SmallQlfModel(), (dir / "no" / "such" / "m.pb").string());
    ADD_FAILURE() << "no exception";
  } catch (const DataError& e) {
    ADD_FAILURE() << "unexpected DataError: " << e.what();
  } catch (const InvalidArgument& e) {
    ADD_FAILURE() << "unexpected InvalidArgument: " << e.what();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("cannot write '"));
  }
}

// ---------------------------------------------------------------------------------------------
// Demonstration batches.

DemonstrationBatch MakeBatch(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Trajectory> trajectories;
  for (int id : {4, 0, 9}) {
    const int samples = 5 + id;
    Trajectory t;
    t.id = id;
    t.time.resize(samples);
    for (int s = 0; s < samples; ++s) t.time(s) = 0.01 * s + 1.0 / 3.0;
    t.position = RandomMatrix(3, samples, rng);
    t.velocity = RandomMatrix(3, samples, rng);
    trajectories.push_back(std::move(t));
  }
  DemonstrationBatch batch;
  batch.skill = "wipe";
  batch.id = BatchId{"robot-7", 12, std::numeric_limits<std::uint64_t>::max() - 1};
  batch.demonstrations = Demonstrations(std::move(trajectories));
  return batch;
}

void ExpectBatchesBitEqual(const DemonstrationBatch& a, const DemonstrationBatch& b) {
  EXPECT_EQ(a.skill, b.skill);
  EXPECT_EQ(a.id, b.id);
  ASSERT_EQ(a.demonstrations.size(), b.demonstrations.size());
  EXPECT_EQ(a.demonstrations.dim(), b.demonstrations.dim());
  for (int i = 0; i < a.demonstrations.size(); ++i) {
    const Trajectory& x = a.demonstrations[i];
    const Trajectory& y = b.demonstrations[i];
    EXPECT_EQ(x.id, y.id);
    ExpectBitEqual(x.time, y.time, "time");
    ExpectBitEqual(x.position, y.position, "position");
    ExpectBitEqual(x.velocity, y.velocity, "velocity");
  }
}

TEST(ModelIoTest, DemonstrationsRoundTrip) {
  const DemonstrationBatch batch = MakeBatch(3);
  ExpectBatchesBitEqual(batch, ParseDemonstrations(SerializeDemonstrations(batch)));
  ExpectBatchesBitEqual(batch, DemonstrationsFromJson(DemonstrationsToJson(batch)));
  const auto dir = TestDir();
  for (const char* name : {"b.pb", "b.json"}) {
    const std::string path = (dir / name).string();
    SaveDemonstrations(batch, path);
    ExpectBatchesBitEqual(batch, LoadDemonstrations(path));
  }
}

TEST(ModelIoTest, DemonstrationsJsonLayoutIsSampleRows) {
  const DemonstrationBatch batch = MakeBatch(4);
  const json j = json::parse(DemonstrationsToJson(batch));
  EXPECT_EQ(j.at("format_version"), 1);
  EXPECT_EQ(j.at("skill"), "wipe");
  EXPECT_EQ(j.at("batch_id").at("robot"), "robot-7");
  EXPECT_EQ(j.at("batch_id").at("epoch"), "12");
  EXPECT_EQ(j.at("dim"), 3);
  const json& t0 = j.at("trajectories")[0];
  const Trajectory& first = batch.demonstrations[0];
  EXPECT_EQ(t0.at("id"), 4);
  EXPECT_EQ(t0.at("time").size(), static_cast<size_t>(first.size()));
  EXPECT_EQ(t0.at("position").at("rows"), first.size());  // T x M, row-major.
  EXPECT_EQ(t0.at("position").at("cols"), 3);
  EXPECT_EQ(t0.at("position").at("data")[1].get<double>(), first.position(1, 0));
  EXPECT_EQ(t0.at("position").at("data")[3].get<double>(), first.position(0, 1));
  EXPECT_EQ(t0.at("velocity").at("data")[5].get<double>(), first.velocity(2, 1));
}

DemonstrationBatch BatchFromEditedJson(const std::function<void(json&)>& edit) {
  json j = json::parse(DemonstrationsToJson(MakeBatch(5)));
  edit(j);
  return DemonstrationsFromJson(j.dump(), {}, "batch.json");
}

TEST(ModelIoTest, MalformedDemonstrationsAreRejected) {
  EXPECT_THAT(InvalidArgumentOf([] { SerializeDemonstrations(DemonstrationBatch{}); }),
              HasSubstr("SerializeDemonstrations: demonstrations is empty"));
  DemonstrationBatch bad_robot = MakeBatch(2);
  bad_robot.id.robot = "r\x80";
  EXPECT_THAT(InvalidArgumentOf([&] { SerializeDemonstrations(bad_robot); }),
              HasSubstr("SerializeDemonstrations: batch_id.robot is not valid UTF-8"));
  EXPECT_THAT(
      DataErrorOf([] { BatchFromEditedJson([](json& j) { j["trajectories"] = json::array(); }); }),
      HasSubstr("batch.json: trajectories is empty"));
  EXPECT_THAT(DataErrorOf([] { BatchFromEditedJson([](json& j) { j["format_version"] = 2; }); }),
              HasSubstr("format_version 2 is newer than supported 1"));
  EXPECT_THAT(DataErrorOf([] { BatchFromEditedJson([](json& j) { j["dim"] = 0; }); }),
              HasSubstr("dim = 0: must be in [1, 1000000]"));
  EXPECT_THAT(DataErrorOf([] {
                BatchFromEditedJson([](json& j) { j["trajectories"][1]["time"].erase(0); });
              }),
              HasSubstr("trajectories[1].position is 5 x 3, expected 4 x 3"));
  EXPECT_THAT(
      DataErrorOf([] {
        BatchFromEditedJson([](json& j) { j["trajectories"][2]["velocity"]["data"].erase(0); });
      }),
      HasSubstr("trajectories[2].velocity: rows * cols = 42 but data holds 41 values"));
  // Trajectory rules come from Demonstrations' constructor, prefixed with the source.
  const std::string msg = DataErrorOf(
      [] { BatchFromEditedJson([](json& j) { j["trajectories"][0]["time"][2] = 0.0; }); });
  EXPECT_THAT(msg, HasSubstr("batch.json: "));
  EXPECT_THAT(msg, HasSubstr("time"));
  EXPECT_THAT(
      DataErrorOf([] { BatchFromEditedJson([](json& j) { j["trajectories"][1]["id"] = 4; }); }),
      HasSubstr("batch.json: "));

  const std::string bytes = SerializeDemonstrations(MakeBatch(6));
  EXPECT_THAT(DataErrorOf([&] { ParseDemonstrations(bytes.substr(0, bytes.size() / 2)); }),
              HasSubstr("<binary batch>: not a binary Protobuf attractor.v1.DemonstrationBatch"));
  const auto dir = TestDir();
  EXPECT_THAT(DataErrorOf([&] { LoadDemonstrations((dir / "none.json").string()); }),
              HasSubstr("cannot open file"));
  EXPECT_THAT(
      InvalidArgumentOf([&] { SaveDemonstrations(MakeBatch(1), (dir / "b.csv").string()); }),
      HasSubstr("extension '.csv'"));
}

}  // namespace
}  // namespace attractor::core
