#include "engine/analysis/model_fit.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <optional>
#include <sstream>

namespace drum::analysis {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The model's Omega_c at A is g / r1 - r2 + fall, with (g, fall) from
// FindUpperHopfRoot, independent of r1 and r2. For an upper bound the fold matters:
// past it the model has no discrete regime at this A (empty result).
struct RootAt {
  double g = kNaN;
  double fall = 0;
  bool past_fold = false;
};
RootAt HopfRootAt(double amplitude_um, double k, double eps) {
  SelkovParams unit;
  unit.eps = eps;
  unit.r1 = 1.0;
  unit.r2 = 0.0;
  unit.k = k;
  StatusOr<UpperHopfRoot> r = FindUpperHopfRoot(amplitude_um, unit);
  RootAt out;
  if (!r.ok()) return out;
  out.g = r->g;
  out.fall = r->fall_rpm;
  out.past_fold = r->past_fold;
  return out;
}

struct Problem {
  std::vector<double> a, y, w;  // amplitude, measured, weight 1/sigma
  std::vector<CriticalBound> bound;
  double eps = 0.01;
};

// True when point i's residual is live at model value `model`: always for a measured
// point, only when violated for a bound.
bool Active(const Problem& pb, int i, double model) {
  switch (pb.bound[i]) {
    case CriticalBound::kUpper:
      return model > pb.y[i];
    case CriticalBound::kLower:
      return model < pb.y[i];
    case CriticalBound::kMeasured:
      break;
  }
  return true;
}

// Weighted residuals and (optionally) their Jacobian at theta = (r1, r2, k).
bool Evaluate(const Problem& pb, const Eigen::Vector3d& th, Eigen::VectorXd* r,
              Eigen::MatrixXd* jac) {
  const int n = static_cast<int>(pb.a.size());
  r->resize(n);
  if (jac) jac->resize(n, 3);
  for (int i = 0; i < n; ++i) {
    // An upper bound compares with the upper Hopf branch itself: past the fold the model
    // has no discrete regime at this A, which respects any upper bound.
    const bool upper = pb.bound[i] == CriticalBound::kUpper;
    const RootAt root = HopfRootAt(pb.a[i], th(2), pb.eps);
    if (!std::isfinite(root.g)) return false;
    const bool gone = upper && root.past_fold;
    const double model = root.g / th(0) - th(1) + root.fall;
    const bool active = !gone && Active(pb, i, model);
    (*r)(i) = active ? pb.w[i] * (model - pb.y[i]) : 0.0;
    if (jac && !active) jac->row(i).setZero();
    if (jac && active) {
      (*jac)(i, 0) = pb.w[i] * (-root.g / (th(0) * th(0)));
      (*jac)(i, 1) = -pb.w[i];
      double dk = 0.0;
      if (pb.a[i] > 0) {
        // d/dk of g / r1 + fall by central differences; one-sided where an upper
        // bound's branch ends within the step.
        const double h = 1e-5 * std::max(1.0, std::abs(th(2)));
        const double k_hi = th(2) + h, k_lo = std::max(1e-12, th(2) - h);
        const RootAt rp = HopfRootAt(pb.a[i], k_hi, pb.eps);
        const RootAt rm = HopfRootAt(pb.a[i], k_lo, pb.eps);
        if (!std::isfinite(rp.g) || !std::isfinite(rm.g)) return false;
        auto value = [&](const RootAt& x) { return x.g / th(0) + x.fall; };
        const bool ok_p = !(upper && rp.past_fold), ok_m = !(upper && rm.past_fold);
        if (ok_p && ok_m) {
          dk = (value(rp) - value(rm)) / (k_hi - k_lo);
        } else if (ok_p) {
          dk = (value(rp) - value(root)) / (k_hi - th(2));
        } else if (ok_m) {
          dk = (value(root) - value(rm)) / (th(2) - k_lo);
        }
      }
      (*jac)(i, 2) = pb.w[i] * dk;
    }
  }
  return true;
}

struct LmRun {
  Eigen::Vector3d theta;
  double chi2 = std::numeric_limits<double>::infinity();
  bool converged = false;
  int iterations = 0;
};

LmRun RunLm(const Problem& pb, Eigen::Vector3d theta, int max_iterations) {
  LmRun run;
  Eigen::VectorXd r;
  Eigen::MatrixXd jac;
  if (!Evaluate(pb, theta, &r, &jac)) return run;
  double chi2 = r.squaredNorm();
  double lambda = 1e-3;
  for (int it = 0; it < max_iterations; ++it) {
    run.iterations = it + 1;
    const Eigen::Matrix3d jtj = jac.transpose() * jac;
    const Eigen::Vector3d grad = jac.transpose() * r;
    bool accepted = false;
    Eigen::Vector3d step = Eigen::Vector3d::Zero();
    double new_chi2 = chi2;
    Eigen::VectorXd new_r;
    for (int tries = 0; tries < 40; ++tries) {
      Eigen::Matrix3d a = jtj;
      for (int d = 0; d < 3; ++d) a(d, d) += lambda * std::max(jtj(d, d), 1e-12);
      // Active set for r2 >= 0 (g(Omega) >= 0 for Omega >= 0): on the bound
      // with the descent direction pointing below it, r2 is held and the step
      // solves for r1 and k alone; any other step is projected onto the bound.
      Eigen::Vector3d rhs = -grad;
      if (theta(1) <= 0 && grad(1) > 0) {
        a.row(1).setZero();
        a.col(1).setZero();
        a(1, 1) = 1;
        rhs(1) = 0;
      }
      step = a.ldlt().solve(rhs);
      Eigen::Vector3d trial = theta + step;
      trial(1) = std::max(trial(1), 0.0);
      step = trial - theta;
      if (step.allFinite() && trial(0) > 0 && trial(2) > 0 &&
          Evaluate(pb, trial, &new_r, nullptr)) {
        new_chi2 = new_r.squaredNorm();
        if (new_chi2 < chi2) {
          accepted = true;
          break;
        }
      }
      lambda *= 4.0;
    }
    if (!accepted) {
      run.converged = true;  // no descent direction left at any damping: a minimum
      break;
    }
    const double rel_change = (chi2 - new_chi2) / std::max(chi2, 1e-300);
    const double rel_step = step.norm() / std::max(theta.norm(), 1e-300);
    theta += step;
    chi2 = new_chi2;
    lambda = std::max(lambda / 8.0, 1e-12);
    if (!Evaluate(pb, theta, &r, &jac)) return run;
    if (rel_change < 1e-12 || rel_step < 1e-10 || chi2 == 0) {
      run.converged = true;
      break;
    }
  }
  run.theta = theta;
  run.chi2 = chi2;
  return run;
}

}  // namespace

const char* CriticalBoundName(CriticalBound b) {
  switch (b) {
    case CriticalBound::kUpper:
      return "upper";
    case CriticalBound::kLower:
      return "lower";
    case CriticalBound::kMeasured:
      break;
  }
  return "measured";
}

namespace {

// The problem of fitting `points` (checked: at least 3, 3 of them measured, finite,
// a sigma for every point or none; max_iterations >= 1) with options.initial's
// eps; *weighted when sigmas are given.
StatusOr<Problem> MakeProblem(const std::vector<CriticalPoint>& points,
                              const ModelFitOptions& options, bool* weighted) {
  if (points.size() < 3) {
    return Status::InvalidArgument("model fit needs at least 3 (A, Omega_c) points, got " +
                                   std::to_string(points.size()));
  }
  if (options.max_iterations < 1) {
    return Status::InvalidArgument("model fit: max_iterations must be >= 1");
  }
  Problem pb;
  pb.eps = options.initial.eps;
  int with_sigma = 0, measured = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (points[i].bound == CriticalBound::kMeasured) ++measured;
    const CriticalPoint& p = points[i];
    if (!std::isfinite(p.amplitude_um) || p.amplitude_um < 0) {
      std::ostringstream os;
      os << "point " << i << ": amplitude " << p.amplitude_um
         << " um is invalid (allowed: finite, >= 0)";
      return Status::InvalidArgument(os.str());
    }
    if (!std::isfinite(p.omega_c_rpm)) {
      return Status::InvalidArgument("point " + std::to_string(i) + ": omega_c is not finite");
    }
    if (std::isfinite(p.sigma_rpm) && p.sigma_rpm > 0) ++with_sigma;
  }
  if (measured < 3) {
    return Status::InvalidArgument("model fit needs at least 3 measured (A, Omega_c) points, got " +
                                   std::to_string(measured) + " (and " +
                                   std::to_string(points.size() - measured) + " bounds)");
  }
  if (with_sigma != 0 && with_sigma != static_cast<int>(points.size())) {
    return Status::InvalidArgument(
        "model fit: sigma must be given (> 0) for every point or for none");
  }
  *weighted = with_sigma > 0;
  for (const CriticalPoint& p : points) {
    pb.a.push_back(p.amplitude_um);
    pb.y.push_back(p.omega_c_rpm);
    pb.w.push_back(*weighted ? 1.0 / p.sigma_rpm : 1.0);
    pb.bound.push_back(p.bound);
  }
  return pb;
}

// The starts of the fit: options.initial, and with options.restarts the corners
// of a box around it (r2 kept >= 0).
std::vector<Eigen::Vector3d> FitStarts(const ModelFitOptions& options) {
  const SelkovParams& ini = options.initial;
  std::vector<Eigen::Vector3d> starts = {{ini.r1, ini.r2, ini.k}};
  if (options.restarts) {
    for (double fr1 : {0.5, 2.0}) {
      for (double dr2 : {-2.0, 2.0}) {
        for (double fk : {0.5, 2.0})
          starts.push_back({ini.r1 * fr1, std::max(0.0, ini.r2 + dr2), ini.k * fk});
      }
    }
  }
  return starts;
}

// The residuals at the fit (rpm), the violated bounds and the rms over the live
// residuals (measured points and violated bounds); returns how many are live and
// the Jacobian in *jac.
int SetResiduals(const Problem& pb, const LmRun& best, const std::vector<CriticalPoint>& points,
                 ModelFitResult* out, Eigen::MatrixXd* jac) {
  Eigen::VectorXd r;
  Evaluate(pb, best.theta, &r, jac);
  double sum_sq = 0;
  int live = 0;  // measured points and violated bounds
  for (size_t i = 0; i < points.size(); ++i) {
    const double res = r(static_cast<int>(i)) / pb.w[i];
    out->residuals_rpm.push_back(res);
    const bool is_bound = points[i].bound != CriticalBound::kMeasured;
    if (is_bound && res != 0) ++out->bounds_violated;
    if (!is_bound || res != 0) {
      sum_sq += res * res;
      ++live;
    }
  }
  out->rms_residual_rpm = std::sqrt(sum_sq / live);
  return live;
}

// The standard errors of (r1, r2, k) from the Jacobian (unweighted: scaled by the
// residual variance over dof); std_errors_valid when every variance is >= 0.
void SetStdErrors(const Eigen::MatrixXd& jac, bool weighted, double chi2, int live,
                  ModelFitResult* out) {
  out->std_errors = {kNaN, kNaN, kNaN};
  const int dof = live - 3;
  // Columns scaled to unit norm before inverting (r1, r2, k differ in scale).
  const Eigen::Vector3d norms = jac.colwise().norm().transpose();
  const Eigen::Vector3d inv_norms =
      (norms.array() > 0).select(norms.cwiseInverse(), Eigen::Vector3d::Zero());
  const Eigen::MatrixXd scaled = jac * inv_norms.asDiagonal();
  const Eigen::Matrix3d jtj = scaled.transpose() * scaled;
  Eigen::FullPivLU<Eigen::Matrix3d> lu(jtj);
  if ((norms.array() > 0).all() && lu.isInvertible() && (weighted || dof > 0)) {
    const Eigen::Matrix3d cov = inv_norms.asDiagonal() * lu.inverse() * inv_norms.asDiagonal() *
                                (weighted ? 1.0 : chi2 / dof);
    bool ok = true;
    for (int d = 0; d < 3; ++d) {
      ok = ok && cov(d, d) >= 0;
      out->std_errors[d] = cov(d, d) >= 0 ? std::sqrt(cov(d, d)) : kNaN;
    }
    out->std_errors_valid = ok;
  }
}

}  // namespace

StatusOr<ModelFitResult> FitSelkovModel(const std::vector<CriticalPoint>& points,
                                        const ModelFitOptions& options) {
  DRUM_RETURN_IF_ERROR(ValidateSelkovParams(options.initial));
  bool weighted = false;
  StatusOr<Problem> pb = MakeProblem(points, options, &weighted);
  if (!pb.ok()) return pb.status();
  LmRun best;
  for (const Eigen::Vector3d& s : FitStarts(options)) {
    LmRun run = RunLm(*pb, s, options.max_iterations);
    if (run.chi2 < best.chi2) best = run;
  }
  if (!std::isfinite(best.chi2)) {
    return Status::Internal("model fit: no start gave a finite objective");
  }

  ModelFitResult out;
  out.weighted = weighted;
  out.params = options.initial;
  out.params.r1 = best.theta(0);
  out.params.r2 = best.theta(1);
  out.params.k = best.theta(2);
  out.chi2 = best.chi2;
  out.converged = best.converged;
  out.iterations = best.iterations;
  out.r2_at_bound = best.theta(1) == 0.0;
  Eigen::MatrixXd jac;
  const int live = SetResiduals(*pb, best, points, &out, &jac);
  SetStdErrors(jac, weighted, best.chi2, live, &out);
  return out;
}

}  // namespace drum::analysis
