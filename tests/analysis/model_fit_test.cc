#include "engine/analysis/model_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace drum::analysis {
namespace {

std::vector<CriticalPoint> Generate(const SelkovParams& truth, double noise_rpm, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_rpm);
  std::vector<CriticalPoint> pts;
  for (double a : {0.0, 0.2, 0.4, 0.55, 0.7, 0.8, 0.9, 1.0, 1.05}) {
    const auto h = FindHopfCrossings(a, truth);
    if (!h.ok() || !h->omega_c_upper_rpm) continue;
    pts.push_back({a, *h->omega_c_upper_rpm + (noise_rpm > 0 ? noise(rng) : 0.0),
                   noise_rpm > 0 ? noise_rpm : 0.0});
  }
  return pts;
}

TEST(ModelFitTest, RecoversKnownParameters) {
  SelkovParams truth;
  truth.r1 = 1.2;
  truth.r2 = 3.1;
  truth.k = 4.5;
  const auto pts = Generate(truth, 0.0, 1);
  ASSERT_GE(pts.size(), 7u);
  ModelFitOptions opt;  // starts at the study's values
  const auto fit = FitSelkovModel(pts, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_TRUE(fit->converged);
  EXPECT_NEAR(fit->params.r1, truth.r1, 1e-4);
  EXPECT_NEAR(fit->params.r2, truth.r2, 1e-4);
  EXPECT_NEAR(fit->params.k, truth.k, 1e-3);
  EXPECT_LT(fit->rms_residual_rpm, 1e-6);
}

TEST(ModelFitTest, NoisyPointsGiveHonestErrors) {
  const SelkovParams truth;  // the study's values
  const auto pts = Generate(truth, 0.05, 99);
  ModelFitOptions opt;
  opt.initial.r1 = 1.0;
  opt.initial.r2 = 2.0;
  opt.initial.k = 4.0;
  const auto fit = FitSelkovModel(pts, opt);
  ASSERT_TRUE(fit.ok());
  EXPECT_TRUE(fit->weighted);
  ASSERT_TRUE(fit->std_errors_valid);
  // Within 4 standard errors of the truth, and the errors are not absurdly large.
  EXPECT_NEAR(fit->params.r1, truth.r1, 4 * fit->std_errors[0]);
  EXPECT_NEAR(fit->params.r2, truth.r2, 4 * fit->std_errors[1]);
  EXPECT_NEAR(fit->params.k, truth.k, 4 * fit->std_errors[2]);
  EXPECT_LT(fit->std_errors[2], 1.0);
  EXPECT_LT(fit->rms_residual_rpm, 0.1);
  // chi^2 per degree of freedom near 1 for correctly weighted data.
  EXPECT_LT(fit->chi2 / (pts.size() - 3), 4.0);
}

// The fit keeps g(Omega) = r1 (Omega + r2) >= 0 for Omega >= 0: a flat
// Omega_c(A) up to A > 1 um (the short DEM sweeps' plateau near 5.4 rpm),
// which an unconstrained fit explains with r2 < 0 (a large r1 makes Omega_c
// insensitive to A), ends on the bound r2 = 0, reported as such, with every
// parameter valid for `drumsim model critical`. With g >= 0 the model cannot
// hold Omega_c flat once f = A^k passes 1: the misfit shows in the residuals.
TEST(ModelFitTest, FlatPointsStopAtTheR2Bound) {
  const std::vector<CriticalPoint> pts = {
      {0.0, 5.4, 0}, {0.555, 5.5, 0}, {0.833, 5.3, 0}, {1.0, 5.6, 0}, {1.166, 5.4, 0}};
  const auto fit = FitSelkovModel(pts);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_GE(fit->params.r2, 0.0);
  EXPECT_TRUE(fit->r2_at_bound) << "r2 = " << fit->params.r2;
  EXPECT_TRUE(ValidateSelkovParams(fit->params).ok());
  const auto h = FindHopfCrossings(0.0, fit->params);
  ASSERT_TRUE(h.ok() && h->omega_c_upper_rpm);
  EXPECT_GT(fit->rms_residual_rpm, 0.3);
  EXPECT_LT(fit->rms_residual_rpm, 2.0);
}

TEST(ModelFitTest, RejectsBadInput) {
  EXPECT_EQ(FitSelkovModel({{0.1, 4.0, 0}, {0.5, 3.9, 0}}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(FitSelkovModel({{0.1, 4.0, 0.1}, {0.5, 3.9, 0}, {0.8, 3.7, 0}}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(FitSelkovModel({{-0.1, 4.0, 0}, {0.5, 3.9, 0}, {0.8, 3.7, 0}}).status().code(),
            StatusCode::kInvalidArgument);
  ModelFitOptions negative_r2;
  negative_r2.initial.r2 = -1.0;
  const auto bad = FitSelkovModel({{0.1, 4.0, 0}, {0.5, 3.9, 0}, {0.8, 3.7, 0}}, negative_r2);
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("r2 = -1"), std::string::npos) << bad.status().message();
  EXPECT_NE(bad.status().message().find(">= 0"), std::string::npos) << bad.status().message();
}

// A respected bound costs nothing: the truth's points plus an upper bound above A_max
// (no discrete regime there) give the same fit as the points alone.
TEST(ModelFitTest, RespectedBoundChangesNothing) {
  SelkovParams truth;
  truth.r1 = 1.2;
  truth.r2 = 3.1;
  truth.k = 4.5;
  auto pts = Generate(truth, 0.0, 1);
  const auto plain = FitSelkovModel(pts);
  ASSERT_TRUE(plain.ok());
  pts.push_back({1.6, 1.5, 0.0, CriticalBound::kUpper});
  const auto bounded = FitSelkovModel(pts);
  ASSERT_TRUE(bounded.ok()) << bounded.status().ToString();
  EXPECT_EQ(bounded->bounds_violated, 0);
  EXPECT_NEAR(bounded->params.r1, plain->params.r1, 1e-6);
  EXPECT_NEAR(bounded->params.k, plain->params.k, 1e-5);
  EXPECT_EQ(bounded->residuals_rpm.back(), 0.0);
}

// Plateau points alone leave A_max free; an upper bound ("continuous at every Omega
// >= 1.5 rpm at A = 1.02 um") pulls the fitted curve below it there, and a lower
// bound is honoured the same way from the other side.
TEST(ModelFitTest, ViolatedBoundsPullTheCurve) {
  std::vector<CriticalPoint> pts = {
      {0.0, 5.0, 0.1}, {0.5, 4.98, 0.1}, {0.8, 4.9, 0.1}, {1.0, 4.7, 0.1}};
  const auto plain = FitSelkovModel(pts);
  ASSERT_TRUE(plain.ok()) << plain.status().ToString();
  auto model_at = [](const SelkovParams& p, double a) {
    StatusOr<double> w = UpperCriticalOmegaExtended(a, p);
    return w.ok() ? *w : std::nan("");
  };
  StatusOr<std::optional<double>> free_at = UpperCriticalOmegaIfAny(1.02, plain->params);
  ASSERT_TRUE(free_at.ok() && free_at->has_value() && **free_at > 1.5)
      << "the bound must bind for this test";
  pts.push_back({1.02, 1.5, 0.1, CriticalBound::kUpper});
  const auto bounded = FitSelkovModel(pts);
  ASSERT_TRUE(bounded.ok()) << bounded.status().ToString();
  EXPECT_TRUE(bounded->converged);
  // Respected: no discrete regime left at 1.2 um, or the upper branch below the bound.
  StatusOr<std::optional<double>> at_bound = UpperCriticalOmegaIfAny(1.02, bounded->params);
  ASSERT_TRUE(at_bound.ok());
  EXPECT_TRUE(!at_bound->has_value() || **at_bound < 1.5 + 0.05) << at_bound->value_or(0);
  EXPECT_EQ(bounded->bounds_violated, at_bound->has_value() && **at_bound > 1.5 ? 1 : 0);
  // The measured points stay close; the one just below the cliff gives more
  // (0.75 rpm with r2 >= 0 enforced).
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(bounded->residuals_rpm[i]), 0.3) << i;
  EXPECT_LT(std::abs(bounded->residuals_rpm[3]), 0.85);

  std::vector<CriticalPoint> low = {{0.0, 5.0, 0.1}, {0.4, 4.98, 0.1}, {0.7, 4.6, 0.1}};
  const auto free_fit = FitSelkovModel(low);
  ASSERT_TRUE(free_fit.ok()) << free_fit.status().ToString();
  ASSERT_LT(model_at(free_fit->params, 0.9), 3.8) << "the bound must bind for this test";
  low.push_back({0.9, 3.8, 0.1, CriticalBound::kLower});
  const auto lower = FitSelkovModel(low);
  ASSERT_TRUE(lower.ok()) << lower.status().ToString();
  EXPECT_GT(model_at(lower->params, 0.9), 3.8 - 0.05);
}

TEST(ModelFitTest, BoundsAloneAreNotEnough) {
  const auto fit = FitSelkovModel({{0.0, 5.0, 0},
                                   {0.5, 4.9, 0},
                                   {1.2, 1.5, 0, CriticalBound::kUpper},
                                   {1.4, 1.5, 0, CriticalBound::kUpper}});
  EXPECT_EQ(fit.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(fit.status().message().find("3 measured"), std::string::npos) << fit.status().message();
}

}  // namespace
}  // namespace drum::analysis
