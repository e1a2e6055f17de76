#include "engine/analysis/hinge_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

namespace drum::analysis {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kSegmentScan = 64;

// Regularised incomplete beta I_x(a, b) by the continued fraction (modified Lentz).
double BetaContinuedFraction(double a, double b, double x) {
  const double tiny = 1e-300;
  double c = 1.0, d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::abs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double h = d;
  for (int m = 1; m <= 1000; ++m) {
    const double m2 = 2.0 * m;
    double aa = m * (b - m) * x / ((a + m2 - 1.0) * (a + m2));
    d = 1.0 + aa * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + aa / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    h *= d * c;
    aa = -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1.0));
    d = 1.0 + aa * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + aa / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-15) break;
  }
  return h;
}

double RegularizedBeta(double x, double a, double b) {
  if (x <= 0) return 0.0;
  if (x >= 1) return 1.0;
  const double ln_front =
      std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  const double front = std::exp(ln_front);
  if (x < (a + 1.0) / (a + b + 2.0)) return front * BetaContinuedFraction(a, b, x) / a;
  return 1.0 - front * BetaContinuedFraction(b, a, 1.0 - x) / b;
}

double FCdf(double f, double d1, double d2) {
  if (f <= 0) return 0.0;
  return RegularizedBeta(d1 * f / (d1 * f + d2), 0.5 * d1, 0.5 * d2);
}

struct Candidate {
  double x_c = 0, sse = std::numeric_limits<double>::infinity(), c = 0, a = 0;
};

}  // namespace

const char* HingeOutcomeName(HingeOutcome o) {
  switch (o) {
    case HingeOutcome::kTransition:
      return "transition";
    case HingeOutcome::kContinuousEverywhere:
      return "continuous_everywhere";
    case HingeOutcome::kDiscreteEverywhere:
      return "discrete_everywhere";
    case HingeOutcome::kInsufficientData:
      return "insufficient_data";
  }
  return "unknown";
}

double FQuantile(double p, double d1, double d2) {
  double lo = 0.0, hi = 1.0;
  while (FCdf(hi, d1, d2) < p && hi < 1e12) hi *= 2.0;
  for (int i = 0; i < 300 && (hi - lo) > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (FCdf(mid, d1, d2) < p) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

double HingeSseAt(const std::vector<double>& x, const std::vector<double>& y, double x_c,
                  double* c_out, double* a_out) {
  const size_t n = x.size();
  double sy = 0, sh = 0, shh = 0, shy = 0;
  for (size_t i = 0; i < n; ++i) {
    const double h = std::max(0.0, x[i] - x_c);
    sy += y[i];
    sh += h;
    shh += h * h;
    shy += h * y[i];
  }
  const double mean_y = sy / n;
  const double mean_h = sh / n;
  const double var_h = shh - n * mean_h * mean_h;
  double a = 0.0;
  if (var_h > 1e-14 * std::max(shh, 1e-300)) a = (shy - n * mean_h * mean_y) / var_h;
  if (!(a > 0)) a = 0.0;
  const double c = mean_y - a * mean_h;
  double sse = 0;
  for (size_t i = 0; i < n; ++i) {
    const double r = y[i] - c - a * std::max(0.0, x[i] - x_c);
    sse += r * r;
  }
  if (c_out) *c_out = c;
  if (a_out) *a_out = a;
  return sse;
}

namespace {

Candidate EvalHinge(const std::vector<double>& x, const std::vector<double>& y, double x_c) {
  Candidate cand;
  cand.x_c = x_c;
  cand.sse = HingeSseAt(x, y, x_c, &cand.c, &cand.a);
  return cand;
}

// The best hinge with its break in [lo, hi]: the segment's ends, the closed-form
// optimum (constant left, line right) when it falls inside, and a scan with a
// golden refinement (robust against several local minima).
Candidate BestHingeInSegment(const std::vector<double>& x, const std::vector<double>& y, double lo,
                             double hi) {
  const int n = static_cast<int>(x.size());
  auto eval = [&](double x_c) { return EvalHinge(x, y, x_c); };
  Candidate seg_best = eval(lo);
  auto consider = [&](double x_c) {
    if (!(x_c >= lo && x_c <= hi)) return;
    const Candidate cand = eval(x_c);
    if (cand.sse < seg_best.sse) seg_best = cand;
  };
  consider(hi);
  // Closed-form: constant on the left group, line on the right group; their
  // intersection is the segment's optimum when it falls inside the segment.
  {
    double sl = 0, nl = 0, sx = 0, sxx = 0, sxy = 0, sy = 0, nr = 0;
    for (int i = 0; i < n; ++i) {
      if (x[i] <= lo) {
        sl += y[i];
        nl += 1;
      } else {
        sx += x[i];
        sxx += x[i] * x[i];
        sxy += x[i] * y[i];
        sy += y[i];
        nr += 1;
      }
    }
    const double den = nr * sxx - sx * sx;
    if (nl > 0 && nr >= 2 && den > 0) {
      const double slope = (nr * sxy - sx * sy) / den;
      const double icpt = (sy - slope * sx) / nr;
      if (slope > 0) consider((sl / nl - icpt) / slope);
    }
  }
  // Scan and golden refinement (robust against several local minima).
  int best_k = 0;
  double best_sse = std::numeric_limits<double>::infinity();
  for (int k = 0; k <= kSegmentScan; ++k) {
    const double x_c = lo + (hi - lo) * k / kSegmentScan;
    const double sse = HingeSseAt(x, y, x_c, nullptr, nullptr);
    if (sse < best_sse) {
      best_sse = sse;
      best_k = k;
    }
  }
  double a_ = lo + (hi - lo) * std::max(0, best_k - 1) / kSegmentScan;
  double b_ = lo + (hi - lo) * std::min(kSegmentScan, best_k + 1) / kSegmentScan;
  const double r = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = b_ - r * (b_ - a_), x2 = a_ + r * (b_ - a_);
  double f1 = HingeSseAt(x, y, x1, nullptr, nullptr), f2 = HingeSseAt(x, y, x2, nullptr, nullptr);
  for (int it = 0; it < 100 && (b_ - a_) > 1e-13 * std::max(1.0, std::abs(a_)); ++it) {
    if (f1 < f2) {
      b_ = x2;
      x2 = x1;
      f2 = f1;
      x1 = b_ - r * (b_ - a_);
      f1 = HingeSseAt(x, y, x1, nullptr, nullptr);
    } else {
      a_ = x1;
      x1 = x2;
      f1 = f2;
      x2 = a_ + r * (b_ - a_);
      f2 = HingeSseAt(x, y, x2, nullptr, nullptr);
    }
  }
  consider(0.5 * (a_ + b_));
  consider(lo + (hi - lo) * best_k / kSegmentScan);
  return seg_best;
}

// Model selection (see the header), among the allowed limits: true when the
// interior hinge `best` is kept against the line and the constant.
// With both limits ruled out, any interior hinge is the answer; only a degenerate
// one falls back to the default choice between the limits.
bool KeepHinge(const Candidate& best, const Candidate& line, const Candidate& constant,
               const HingeFit& fit, const HingeOptions& options) {
  const int n = fit.n;
  const bool use_line = options.allow_continuous_everywhere;
  const bool use_const = options.allow_discrete_everywhere;
  const double dof = n - 3;
  bool keep_hinge = best.a > 0 && best.x_c > fit.x_min && best.x_c < fit.x_max;
  if (keep_hinge && dof > 0) {
    const double s2 = best.sse / dof;
    if (s2 > 0) {
      const double f_line = (line.sse - best.sse) / s2;
      const double f_const = 0.5 * (constant.sse - best.sse) / s2;
      keep_hinge = (!use_line || f_line > FQuantile(0.95, 1, dof)) &&
                   (!use_const || f_const > FQuantile(0.95, 2, dof));
    } else {
      // A perfect hinge fit: keep it only if no allowed limit is also perfect.
      keep_hinge = (!use_line || line.sse > 0) && (!use_const || constant.sse > 0);
    }
  } else if (keep_hinge) {
    keep_hinge = (!use_line || best.sse < line.sse) && (!use_const || best.sse < constant.sse);
  }
  return keep_hinge;
}

// No interior hinge: line (continuous everywhere) against constant (discrete
// everywhere); the slope must be significant, F test with F(1, n-2).
void ChooseLimit(const Candidate& line, const Candidate& constant, const HingeOptions& options,
                 HingeFit* fit_out) {
  HingeFit& fit = *fit_out;
  const int n = fit.n;
  const bool both_off = !options.allow_continuous_everywhere && !options.allow_discrete_everywhere;
  const bool use_line = options.allow_continuous_everywhere;
  const bool use_const = options.allow_discrete_everywhere;
  // Line against constant: the slope must be significant, F test with F(1, n-2).
  bool line_wins = line.a > 0 && line.sse < constant.sse;
  if (line_wins && line.sse > 0) {
    line_wins = (constant.sse - line.sse) / (line.sse / (n - 2)) > FQuantile(0.95, 1, n - 2);
  }
  if (!both_off && !use_line) line_wins = false;
  if (!both_off && !use_const && line.a > 0) line_wins = true;
  if (line_wins) {
    fit.outcome = HingeOutcome::kContinuousEverywhere;
    fit.omega_c = fit.x_min;
    fit.c = line.c;
    fit.a = line.a;
    fit.sse = line.sse;
  } else {
    fit.outcome = HingeOutcome::kDiscreteEverywhere;
    fit.omega_c = fit.x_max;
    fit.c = constant.c;
    fit.a = 0.0;
    fit.sse = constant.sse;
  }
}

// Standard error of Omega_c from the linearised model (NaN when singular).
void SetOmegaCStderr(const std::vector<double>& x, const Candidate& best, double dof,
                     HingeFit* fit_out) {
  HingeFit& fit = *fit_out;
  const int n = fit.n;
  Eigen::MatrixXd jac(n, 3);
  for (int i = 0; i < n; ++i) {
    const bool right = x[i] > best.x_c;
    jac(i, 0) = 1.0;
    jac(i, 1) = right ? x[i] - best.x_c : 0.0;
    jac(i, 2) = right ? -best.a : 0.0;
  }
  // Columns scaled to unit norm first: y may be in J (~1e-8), x in rpm (~1).
  const Eigen::Vector3d norms = jac.colwise().norm().transpose();
  if ((norms.array() > 0).all()) {
    const Eigen::MatrixXd scaled = jac * norms.cwiseInverse().asDiagonal();
    const Eigen::Matrix3d jtj = scaled.transpose() * scaled;
    Eigen::FullPivLU<Eigen::Matrix3d> lu(jtj);
    if (lu.isInvertible()) {
      const double var = (best.sse / dof) * lu.inverse()(2, 2) / (norms(2) * norms(2));
      if (var >= 0) fit.omega_c_stderr = std::sqrt(var);
    }
  }
}

// Profile-likelihood interval of Omega_c: walk outwards from the optimum on a fine
// grid over the data range and bisect the last crossing of the threshold on each side.
void SetProfileInterval(const std::vector<double>& x, const std::vector<double>& y,
                        const Candidate& best, double dof, HingeFit* fit_out) {
  HingeFit& fit = *fit_out;
  const double threshold = best.sse * (1.0 + FQuantile(0.95, 1, dof) / dof);
  auto prof = [&](double x_c) { return HingeSseAt(x, y, x_c, nullptr, nullptr); };
  const int grid = 4000;
  const double step = (fit.x_max - fit.x_min) / grid;
  double last_in_low = best.x_c, last_in_high = best.x_c;
  for (int k = 0; k <= grid; ++k) {
    const double x_c = fit.x_min + k * step;
    if (prof(x_c) <= threshold) {
      last_in_low = std::min(last_in_low, x_c);
      last_in_high = std::max(last_in_high, x_c);
    }
  }
  auto refine = [&](double inside, double outside) {
    for (int it = 0; it < 100; ++it) {
      const double mid = 0.5 * (inside + outside);
      if (prof(mid) <= threshold) {
        inside = mid;
      } else {
        outside = mid;
      }
    }
    return inside;
  };
  if (last_in_low <= fit.x_min) {
    fit.interval_low = fit.x_min;
    fit.interval_low_bounded = false;
  } else {
    fit.interval_low = refine(last_in_low, std::max(fit.x_min, last_in_low - step));
    fit.interval_low_bounded = true;
  }
  if (last_in_high >= fit.x_max) {
    fit.interval_high = fit.x_max;
    fit.interval_high_bounded = false;
  } else {
    fit.interval_high = refine(last_in_high, std::min(fit.x_max, last_in_high + step));
    fit.interval_high_bounded = true;
  }
}

}  // namespace

StatusOr<HingeFit> FitHinge(const std::vector<double>& x, const std::vector<double>& y,
                            const HingeOptions& options) {
  if (x.size() != y.size()) {
    return Status::InvalidArgument("hinge fit: x and y have different lengths");
  }
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      return Status::InvalidArgument("hinge fit: non-finite value in row " + std::to_string(i));
    }
  }
  HingeFit fit;
  fit.n = static_cast<int>(x.size());
  fit.omega_c_stderr = fit.interval_low = fit.interval_high = kNaN;
  std::vector<double> xs = x;
  std::sort(xs.begin(), xs.end());
  xs.erase(std::unique(xs.begin(), xs.end()), xs.end());
  if (fit.n < 3 || xs.size() < 3) {
    fit.outcome = HingeOutcome::kInsufficientData;
    fit.omega_c = fit.c = fit.a = fit.sse = kNaN;
    if (!xs.empty()) {
      fit.x_min = xs.front();
      fit.x_max = xs.back();
    }
    return fit;
  }
  const int n = fit.n;
  fit.x_min = xs.front();
  fit.x_max = xs.back();

  auto eval = [&](double x_c) { return EvalHinge(x, y, x_c); };
  Candidate line = eval(fit.x_min);      // every point right of the break: a line
  Candidate constant = eval(fit.x_max);  // no point right of the break: a constant
  fit.sse_line = line.sse;
  fit.sse_constant = constant.sse;

  // Best interior hinge, segment by segment.
  Candidate best;
  for (size_t s = 0; s + 1 < xs.size(); ++s) {
    const Candidate seg_best = BestHingeInSegment(x, y, xs[s], xs[s + 1]);
    if (seg_best.sse < best.sse) best = seg_best;
  }
  fit.sse_hinge = best.sse;

  const double dof = n - 3;
  if (!KeepHinge(best, line, constant, fit, options)) {
    ChooseLimit(line, constant, options, &fit);
    return fit;
  }
  fit.outcome = HingeOutcome::kTransition;
  fit.omega_c = best.x_c;
  fit.c = best.c;
  fit.a = best.a;
  fit.sse = best.sse;
  if (dof <= 0) return fit;

  SetOmegaCStderr(x, best, dof, &fit);
  SetProfileInterval(x, y, best, dof, &fit);
  return fit;
}

HingeOptions HingeOptionsFromRegimes(const std::vector<double>& x,
                                     const std::vector<std::string>& regimes) {
  HingeOptions options;
  if (x.empty() || regimes.size() != x.size()) return options;
  const size_t lo = std::min_element(x.begin(), x.end()) - x.begin();
  const size_t hi = std::max_element(x.begin(), x.end()) - x.begin();
  options.allow_continuous_everywhere = regimes[lo] != "discrete";
  options.allow_discrete_everywhere = regimes[hi] != "continuous";
  return options;
}

}  // namespace drum::analysis
