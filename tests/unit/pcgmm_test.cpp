// PC-GMM: sampler invariants against independent recomputation, separation of trajectories that
// share positions but not directions, determinism, dense/sparse agreement, option validation.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <iostream>
#include <map>
#include <numeric>
#include <random>
#include <set>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/gaussian.hpp"
#include "attractor/learning/similarity.hpp"
#include "attractor/model/error.hpp"
#include "datasets.hpp"
#include "pcgmm_internal.hpp"
#include "synthetic.hpp"

namespace attractor::core {
namespace {

using testing::AppendCircle;
using testing::AppendGaussianStroke;
using testing::AppendSegment;
using ::testing::HasSubstr;
using testing::Purity;

PointSet OpposingLines(std::uint64_t seed, int samples = 150) {
  std::mt19937_64 rng(seed);
  PointSet p;
  p.position.resize(2, 0);
  p.velocity.resize(2, 0);
  AppendSegment(p, {0.0, 0.0}, {10.0, 0.0}, samples, 0.05, 0, rng);
  AppendSegment(p, {10.0, 0.1}, {0.0, 0.1}, samples, 0.05, 1, rng);
  return p;
}

std::vector<int> Groups(const PointSet& p) { return p.demo; }

// Union-find over the links: the partition the link graph implies.
std::vector<int> ComponentsOf(const std::vector<int>& links) {
  std::vector<int> parent(links.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::function<int(int)> find = [&](int a) {
    return parent[a] == a ? a : parent[a] = find(parent[a]);
  };
  for (size_t i = 0; i < links.size(); ++i) parent[find(static_cast<int>(i))] = find(links[i]);
  std::vector<int> out(links.size());
  for (size_t i = 0; i < links.size(); ++i) out[i] = find(static_cast<int>(i));
  return out;
}

// Two labelings describe the same partition.
bool SamePartition(const std::vector<int>& a, const std::vector<int>& b) {
  std::map<int, int> ab, ba;
  for (size_t i = 0; i < a.size(); ++i) {
    auto [it1, new1] = ab.try_emplace(a[i], b[i]);
    auto [it2, new2] = ba.try_emplace(b[i], a[i]);
    if (it1->second != b[i] || it2->second != a[i]) return false;
  }
  return true;
}

TEST(LinkSampler, TablesAndLogPosteriorMatchAnIndependentRecomputation) {
  PointSet p = OpposingLines(7, 60);
  SimilarityOptions so;
  const double l = EstimateLengthScale(p.position, so, 1);
  const Eigen::MatrixXd dense = DenseSimilarity(p, l, so);
  so.cutoff = 0.0;
  so.max_neighbors = 0;
  const SparseSimilarity delta = ComputeSparseSimilarity(p, l, so, 1);
  NiwPrior prior = NiwPrior::FromData(p.position);
  NiwPrior centered = prior;
  centered.mu0.setZero();
  const Eigen::MatrixXd x = p.position.colwise() - prior.mu0;
  const double alpha = 2.0;
  internal::LinkSampler sampler(x, delta, centered, alpha, 42);
  std::vector<int> init(p.size());
  std::iota(init.begin(), init.end(), 0);
  sampler.Initialize(init);
  for (int sweep = 0; sweep < 5; ++sweep) {
    sampler.Sweep();
    const std::vector<int> labels = sampler.Labels();
    ASSERT_TRUE(SamePartition(labels, ComponentsOf(sampler.links()))) << "sweep " << sweep;
    // Independent log posterior: eq. 5 prior from the dense matrix + NIW marginal per table.
    double expected = 0.0;
    for (int i = 0; i < p.size(); ++i) {
      const double norm = dense.row(i).sum() + alpha;
      const int j = sampler.links()[i];
      expected += std::log(j == i ? alpha : dense(i, j)) - std::log(norm);
    }
    std::map<int, std::vector<int>> members;
    for (int i = 0; i < p.size(); ++i) members[labels[i]].push_back(i);
    for (const auto& [t, idx] : members) {
      Eigen::MatrixXd pts(2, static_cast<int>(idx.size()));
      for (size_t c = 0; c < idx.size(); ++c) pts.col(static_cast<int>(c)) = p.position.col(idx[c]);
      expected += NiwLogMarginal(prior, SufficientStats::Of(pts));
    }
    EXPECT_NEAR(sampler.LogPosterior(), expected, 1e-7 * std::abs(expected)) << "sweep " << sweep;
    EXPECT_EQ(sampler.tables(), static_cast<int>(members.size()));
  }
}

TEST(Pcgmm, SeparatesOpposingParallelLinesThatShareTheirPositions) {
  const PointSet p = OpposingLines(3);
  PcgmmOptions o;
  o.seed = 11;
  const ClusterResult r = FitPcgmm(p, o);
  EXPECT_GE(r.summary.K, 2);
  EXPECT_GE(Purity(r.labels, Groups(p)), 0.98) << "K = " << r.summary.K;
  // An EM-GMM on positions alone cannot tell the two lines apart.
  EmOptions eo;
  eo.k_max = 8;
  const ClusterResult em = FitEmGmm(p, eo);
  EXPECT_LT(Purity(em.labels, Groups(p)), 0.8) << "EM K = " << em.summary.K;
}

TEST(Pcgmm, RecoversKForSeparateGaussianStrokesWithDistinctDirections) {
  // Four strokes whose points are Gaussian along and across their direction (one Gaussian per
  // stroke is the true model), far enough apart that no link crosses between them.
  // Note: the ddCRP's link prior puts no price on a point's table assignment, so a long stroke
  // of many points is split into pieces (the partition likelihood of a Gaussian's halves beats
  // the whole); strokes of this size are kept whole, which is the known answer checked here.
  for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
    std::mt19937_64 rng(seed);
    PointSet p;
    p.position.resize(2, 0);
    p.velocity.resize(2, 0);
    AppendGaussianStroke(p, {0.0, 0.0}, {1.0, 0.0}, 1.0, 0.1, 60, 0, rng);
    AppendGaussianStroke(p, {10.0, 0.0}, {0.0, 1.0}, 1.0, 0.1, 60, 1, rng);
    AppendGaussianStroke(p, {0.0, 10.0}, Eigen::Vector2d(-1.0, -1.0).normalized(), 1.0, 0.1, 60, 2,
                         rng);
    AppendGaussianStroke(p, {10.0, 10.0}, Eigen::Vector2d(1.0, -1.0).normalized(), 1.0, 0.1, 60, 3,
                         rng);
    PcgmmOptions o;
    o.seed = seed;
    const ClusterResult r = FitPcgmm(p, o);
    EXPECT_EQ(r.summary.K, 4) << "seed " << seed;
    EXPECT_DOUBLE_EQ(Purity(r.labels, Groups(p)), 1.0) << "seed " << seed;
  }
}

TEST(Pcgmm, SeparatesConcentricCircles) {
  std::mt19937_64 rng(9);
  PointSet p;
  p.position.resize(2, 0);
  p.velocity.resize(2, 0);
  AppendCircle(p, 1.0, true, 200, 0.02, 0, rng);
  AppendCircle(p, 1.6, false, 300, 0.02, 1, rng);
  PcgmmOptions o;
  o.seed = 2;
  const ClusterResult r = FitPcgmm(p, o);
  EXPECT_GE(Purity(r.labels, Groups(p)), 0.95) << "K = " << r.summary.K;
  EXPECT_GE(r.summary.K, 4);  // a circle is not one Gaussian
}

TEST(Pcgmm, SameSeedSameLabelsAndDifferentSeedRunsIndependently) {
  const PointSet p = OpposingLines(4);
  PcgmmOptions o;
  o.seed = 123;
  const ClusterResult a = FitPcgmm(p, o);
  const ClusterResult b = FitPcgmm(p, o);
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.summary.log_posterior, b.summary.log_posterior);
  o.seed = 124;
  const ClusterResult c = FitPcgmm(p, o);
  EXPECT_NE(a.summary.log_posterior, c.summary.log_posterior);
}

TEST(Pcgmm, DenseAndSparseWithoutCutoffAreIdentical) {
  const PointSet p = OpposingLines(8, 80);
  PcgmmOptions o;
  o.similarity.cutoff = 0.0;
  o.similarity.max_neighbors = 0;
  o.sparse = false;
  const ClusterResult dense = FitPcgmm(p, o);
  o.sparse = true;
  const ClusterResult sparse = FitPcgmm(p, o);
  EXPECT_EQ(dense.labels, sparse.labels);
  EXPECT_EQ(dense.summary.log_posterior, sparse.summary.log_posterior);
}

TEST(Pcgmm, SparseWithCutoffAgreesWithDenseOnSmallData) {
  const PointSet p = OpposingLines(8, 80);
  PcgmmOptions o;
  o.sparse = false;
  const ClusterResult dense = FitPcgmm(p, o);
  o.sparse = true;
  o.similarity.cutoff = 1e-6;
  o.similarity.max_neighbors = 40;
  const ClusterResult sparse = FitPcgmm(p, o);
  EXPECT_GE(Purity(sparse.labels, Groups(p)), 0.98);
  EXPECT_GE(Purity(dense.labels, Groups(p)), 0.98);
  EXPECT_NEAR(sparse.summary.K, dense.summary.K, 2);
}

TEST(Pcgmm, PriorsSumToOneOverThePointsClustered) {
  const PointSet p = OpposingLines(1);
  const ClusterResult r = FitPcgmm(p, {});
  EXPECT_NEAR(r.mixture.priors.sum(), 1.0, 1e-12);
  ASSERT_EQ(static_cast<int>(r.labels.size()), p.size());
  for (int k = 0; k < r.mixture.size(); ++k) {
    const auto n_k = std::count(r.labels.begin(), r.labels.end(), k);
    EXPECT_NEAR(r.mixture.priors(k), static_cast<double>(n_k) / p.size(), 1e-12);
  }
  EXPECT_NO_THROW(r.mixture.Validate());
  EXPECT_EQ(static_cast<int>(r.summary.log_posterior.size()), 50);
  EXPECT_GE(r.summary.map_iteration, 0);
}

TEST(Pcgmm, EveryInitReachesTheSameSeparation) {
  const PointSet p = OpposingLines(6);
  for (auto init :
       {PcgmmOptions::Init::kSelf, PcgmmOptions::Init::kSuccessor, PcgmmOptions::Init::kNearest}) {
    PcgmmOptions o;
    o.init = init;
    const ClusterResult r = FitPcgmm(p, o);
    EXPECT_GE(Purity(r.labels, Groups(p)), 0.98) << "init " << static_cast<int>(init);
  }
}

std::string ErrorOf(const PcgmmOptions& o, const PointSet& p) {
  try {
    FitPcgmm(p, o);
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "<no error>";
}

// Fraction of points that sit in a component drawn (>= 95 %) from a single group: the measure of
// physical consistency used here (a component mixing trajectories that move in different
// directions scores 0 for all its points).
double PureFraction(const std::vector<int>& labels, const std::vector<int>& group) {
  std::map<int, std::map<int, int>> count;
  for (size_t i = 0; i < labels.size(); ++i) count[labels[i]][group[i]]++;
  int pure = 0;
  for (const auto& [k, by_group] : count) {
    int total = 0, top = 0;
    for (const auto& [g, c] : by_group) {
      total += c;
      top = std::max(top, c);
    }
    if (top >= 0.95 * total) pure += total;
  }
  return static_cast<double>(pure) / static_cast<double>(labels.size());
}

void ExpectPcgmmSeparatesWhatEmMixes(const std::string& path, int first_of_second_group,
                                     double em_at_most) {
  const PointSet p = Flatten(LoadCsv(path));
  std::vector<int> group(p.size());
  for (int i = 0; i < p.size(); ++i) group[i] = p.demo[i] >= first_of_second_group ? 1 : 0;
  PcgmmOptions o;
  o.seed = 1;
  const ClusterResult pc = FitPcgmm(p, o);
  const ClusterResult em = FitEmGmm(p, EmOptions{});
  const double pc_pure = PureFraction(pc.labels, group);
  const double em_pure = PureFraction(em.labels, group);
  std::cout << path << ": PC-GMM K = " << pc.summary.K << ", pure fraction " << pc_pure
            << "; EM K = " << em.summary.K << ", pure fraction " << em_pure << "\n";
  EXPECT_GE(pc_pure, 0.99);
  EXPECT_LE(em_pure, em_at_most);
  EXPECT_GT(pc_pure, em_pure + 0.02);
}

TEST(PcgmmDatasets, ConcentricCirclesAreSeparatedWhereEmMixesThem) {
  ATTRACTOR_REQUIRE_DATASET(path, "pcgmm-2d/2D_concentric.csv");
  ExpectPcgmmSeparatesWhatEmMixes(path, 1, 0.95);
}

TEST(PcgmmDatasets, OpposingMotionsAreSeparatedWhereEmMixesThem) {
  ATTRACTOR_REQUIRE_DATASET(path, "pcgmm-2d/2D_opposing.csv");
  ExpectPcgmmSeparatesWhatEmMixes(path, 4, 0.97);
}

// Physical consistency at equal K (the paper's claim): with the compact defaults, PC-GMM's
// components are more coherent in direction than EM's with the same number of components.
void ExpectMoreConsistentThanEmAtEqualK(const std::string& path, double margin) {
  const PointSet p = Flatten(LoadCsv(path));
  const ClusterResult pc = Cluster(p, ClusteringOptions{});
  ClusteringOptions em;
  em.method = ClusterMethod::kEm;
  em.em.k_min = em.em.k_max = pc.summary.K;
  const ClusterResult e = Cluster(p, em);
  ASSERT_EQ(e.summary.K, pc.summary.K);
  const double r_pc = MeanResultantLength(pc.mixture, p);
  const double r_em = MeanResultantLength(e.mixture, p);
  std::cout << path << ": K = " << pc.summary.K << ", mean resultant length PC-GMM " << r_pc
            << ", EM " << r_em << "\n";
  EXPECT_GT(r_pc, r_em + margin);
}

TEST(PcgmmDatasets, ConcentricComponentsAreMoreConsistentThanEmAtEqualK) {
  ATTRACTOR_REQUIRE_DATASET(path, "pcgmm-2d/2D_concentric.csv");
  ExpectMoreConsistentThanEmAtEqualK(path, 0.15);
}

TEST(PcgmmDatasets, OpposingComponentsAreMoreConsistentThanEmAtEqualK) {
  ATTRACTOR_REQUIRE_DATASET(path, "pcgmm-2d/2D_opposing.csv");
  ExpectMoreConsistentThanEmAtEqualK(path, 0.08);
}

TEST(MeanResultantLength, IsOneForAlignedAndLowForOpposingComponents) {
  const PointSet p = OpposingLines(3, 100);  // two lines on the same positions, opposite ways
  Mixture one;
  one.priors = Eigen::VectorXd::Ones(1);
  one.means = {p.position.rowwise().mean()};
  const Eigen::MatrixXd centred = p.position.colwise() - one.means[0];
  one.covariances = {centred * centred.transpose() / (p.size() - 1.0) +
                     1e-6 * Eigen::MatrixXd::Identity(2, 2)};
  EXPECT_LT(MeanResultantLength(one, p), 0.1);  // one component mixing both directions
  // Each point's own direction, one line only: every component coherent.
  PointSet forward = p;
  for (int i = 0; i < p.size(); ++i) forward.velocity.col(i) = Eigen::Vector2d(1.0, 0.0);
  EXPECT_NEAR(MeanResultantLength(one, forward), 1.0, 1e-12);
  Mixture three = one;
  three.means[0] = Eigen::Vector3d::Zero();
  three.covariances[0] = Eigen::Matrix3d::Identity();
  try {
    MeanResultantLength(three, p);
    ADD_FAILURE() << "a 3-D mixture on 2-D points must be rejected";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(e.what(), HasSubstr("the mixture has dimension 3, the points 2"));
  }
}

TEST(PcgmmOptions, RejectsEachInvalidField) {
  const PointSet p = OpposingLines(1, 20);
  PcgmmOptions o;
  o.alpha = 0.0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("PcgmmOptions.alpha = 0"));
  o = {};
  o.kappa0 = -1.0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("PcgmmOptions.kappa0"));
  o = {};
  o.nu0 = 0.5;  // M = 2: must be > 1
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("PcgmmOptions.nu0 = 0.5"));
  o = {};
  o.lambda0_scale = std::nan("");
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("PcgmmOptions.lambda0_scale"));
  o = {};
  o.sweeps = 0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("PcgmmOptions.sweeps = 0: must be >= 1"));
  o = {};
  o.similarity.sensitivity = 0.0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("SimilarityOptions.sensitivity"));
  o = {};
  o.similarity.cutoff = 2.0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("SimilarityOptions.cutoff"));
  o = {};
  o.similarity.max_neighbors = -1;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("SimilarityOptions.max_neighbors"));
  o = {};
  o.similarity.length_scale = -1.0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("SimilarityOptions.length_scale"));
  o = {};
  o.similarity.max_points_for_mode = 1;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("SimilarityOptions.max_points_for_mode"));
  o = {};
  o.finalize.min_cluster_size = 0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("FinalizeOptions.min_cluster_size"));
  o = {};
  o.finalize.min_eigen_ratio = 1.5;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("FinalizeOptions.min_eigen_ratio"));
  o = {};
  o.finalize.min_eigen_relative = -1.0;
  EXPECT_THAT(ErrorOf(o, p), HasSubstr("FinalizeOptions.min_eigen_relative"));
}

TEST(PcgmmPoints, RejectsBadPoints) {
  PointSet p = OpposingLines(1, 20);
  p.position(1, 7) = std::nan("");
  EXPECT_THAT(ErrorOf({}, p), HasSubstr("points.position(1, 7)"));
  p = OpposingLines(1, 20);
  p.velocity(0, 3) = std::numeric_limits<double>::infinity();
  EXPECT_THAT(ErrorOf({}, p), HasSubstr("points.velocity(0, 3)"));
  p = OpposingLines(1, 20);
  p.velocity.resize(2, 5);
  EXPECT_THAT(ErrorOf({}, p), HasSubstr("points.velocity is 2 x 5"));
  PointSet one;
  one.position = Eigen::MatrixXd::Zero(2, 1);
  one.velocity = Eigen::MatrixXd::Zero(2, 1);
  EXPECT_THAT(ErrorOf({}, one), HasSubstr("need at least 2"));
  PointSet same;
  same.position = Eigen::MatrixXd::Ones(2, 10);
  same.velocity = Eigen::MatrixXd::Ones(2, 10);
  EXPECT_THAT(ErrorOf({}, same), HasSubstr("coincide"));
}

TEST(Similarity, SparseWithoutCutoffHoldsExactlyTheDenseEntries) {
  const PointSet p = OpposingLines(2, 40);
  for (auto rule : {LengthScaleRule::kPaper, LengthScaleRule::kReference}) {
    SimilarityOptions so;
    so.rule = rule;
    so.cutoff = 0.0;
    so.max_neighbors = 0;
    const double l = EstimateLengthScale(p.position, so, 1);
    const Eigen::MatrixXd dense = DenseSimilarity(p, l, so);
    const SparseSimilarity sparse = ComputeSparseSimilarity(p, l, so, 1);
    Eigen::MatrixXd rebuilt = Eigen::MatrixXd::Zero(p.size(), p.size());
    for (int i = 0; i < sparse.rows(); ++i) {
      for (int e = sparse.row_start[i]; e < sparse.row_start[i + 1]; ++e) {
        rebuilt(i, sparse.col[e]) = sparse.weight[e];
      }
    }
    EXPECT_LT((rebuilt - dense).cwiseAbs().maxCoeff(), 1e-15);
    // With a cutoff, the entries kept are the dense ones >= cutoff and nothing else.
    so.cutoff = 1e-3;
    const SparseSimilarity cut = ComputeSparseSimilarity(p, l, so, 1);
    int expected = 0;
    for (int i = 0; i < p.size(); ++i)
      for (int j = 0; j < p.size(); ++j) expected += (i != j && dense(i, j) >= 1e-3);
    EXPECT_EQ(static_cast<int>(cut.nonzeros()), expected);
  }
}

TEST(Similarity, DirectionalityAndLocality) {
  SimilarityOptions so;
  const Eigen::Vector2d x(0, 0), y(0.5, 0), v(1, 0), w(-1, 0), u(0, 1), zero(0, 0);
  EXPECT_DOUBLE_EQ(XiSimilarity(x, x, v, v, 1.0, so), 2.0);
  EXPECT_DOUBLE_EQ(XiSimilarity(x, x, v, w, 1.0, so), 0.0);
  EXPECT_DOUBLE_EQ(XiSimilarity(x, x, v, u, 1.0, so), 1.0);
  EXPECT_DOUBLE_EQ(XiSimilarity(x, x, v, zero, 1.0, so), 1.0);  // no direction: neutral
  EXPECT_NEAR(XiSimilarity(x, y, v, v, 2.0, so), 2.0 * std::exp(-2.0 * 0.25), 1e-15);
  so.rule = LengthScaleRule::kReference;
  EXPECT_NEAR(XiSimilarity(x, y, v, v, 2.0, so), 2.0 * std::exp(-2.0 * 0.5), 1e-15);
}

TEST(Similarity, LengthScaleIsTheInverseModeOfTheDistances) {
  // Points on a line at spacing 1: the pairwise distances 1..n-1 occur n-1..1 times, so the
  // squared-distance histogram peaks at its first bin; l = sensitivity / (2 mode).
  Eigen::MatrixXd x(1, 200);
  for (int i = 0; i < 200; ++i) x(0, i) = i;
  SimilarityOptions so;
  const double l = EstimateLengthScale(x, so, 1);
  EXPECT_GT(l, 0.0);
  so.length_scale = 0.25;
  EXPECT_EQ(EstimateLengthScale(x, so, 1), 0.25);
  so.length_scale = 0.0;
  so.sensitivity = 4.0;
  EXPECT_NEAR(EstimateLengthScale(x, so, 1), 2.0 * l, 1e-12 * l);
  // The subset for large N is deterministic given the seed.
  Eigen::MatrixXd big = Eigen::MatrixXd::Random(2, 5000);
  so.sensitivity = 2.0;
  EXPECT_EQ(EstimateLengthScale(big, so, 5), EstimateLengthScale(big, so, 5));
}

}  // namespace
}  // namespace attractor::core
