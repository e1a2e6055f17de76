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

TEST(ModelFitTest, RejectsBadInput) {
  EXPECT_EQ(FitSelkovModel({{0.1, 4.0, 0}, {0.5, 3.9, 0}}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(FitSelkovModel({{0.1, 4.0, 0.1}, {0.5, 3.9, 0}, {0.8, 3.7, 0}}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(FitSelkovModel({{-0.1, 4.0, 0}, {0.5, 3.9, 0}, {0.8, 3.7, 0}}).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace drum::analysis
