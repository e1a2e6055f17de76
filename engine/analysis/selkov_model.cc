#include "engine/analysis/selkov_model.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace drum::analysis {
namespace {

constexpr int kScanIntervals = 4096;
constexpr double kMaxSteps = 5e7;

// Bisection of a sign change of h on [a, b] (h(a), h(b) of opposite signs) to
// machine precision.
template <typename Fn>
double Bisect(Fn h, double a, double b) {
  double ha = h(a);
  for (int i = 0; i < 200; ++i) {
    const double m = 0.5 * (a + b);
    if (m <= a || m >= b) break;
    const double hm = h(m);
    if (hm == 0) return m;
    if ((hm > 0) == (ha > 0)) {
      a = m;
      ha = hm;
    } else {
      b = m;
    }
  }
  return 0.5 * (a + b);
}

// Golden-section maximisation of h on [a, b].
template <typename Fn>
double GoldenMax(Fn h, double a, double b) {
  const double r = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = b - r * (b - a), x2 = a + r * (b - a);
  double h1 = h(x1), h2 = h(x2);
  for (int i = 0; i < 200 && (b - a) > 1e-15 * std::max(1.0, std::abs(a)); ++i) {
    if (h1 < h2) {
      a = x1;
      x1 = x2;
      h1 = h2;
      x2 = a + r * (b - a);
      h2 = h(x2);
    } else {
      b = x2;
      x2 = x1;
      h2 = h1;
      x1 = b - r * (b - a);
      h1 = h(x1);
    }
  }
  return 0.5 * (a + b);
}

// The maximum of H(f, .) on [g_lo, g_hi]: scan then golden refinement around the best
// scan point. Returns {argmax, max}.
std::pair<double, double> MaxHopfOnRange(double f, double eps, double g_lo, double g_hi) {
  auto h = [&](double g) { return HopfFunction(f, g, eps); };
  const double step = (g_hi - g_lo) / kScanIntervals;
  int best = 0;
  double best_h = h(g_lo);
  for (int i = 1; i <= kScanIntervals; ++i) {
    const double hi = h(g_lo + i * step);
    if (hi > best_h) {
      best_h = hi;
      best = i;
    }
  }
  const double a = g_lo + std::max(0, best - 1) * step;
  const double b = g_lo + std::min(kScanIntervals, best + 1) * step;
  const double g = GoldenMax(h, a, b);
  const double hg = h(g);
  if (hg >= best_h) return {g, hg};
  return {g_lo + best * step, best_h};
}

}  // namespace

Status ValidateSelkovParams(const SelkovParams& p) {
  auto bad = [](const char* name, double v, const char* range) {
    std::ostringstream os;
    os << "model parameter " << name << " = " << v << " is out of range (allowed: " << range << ")";
    return Status::InvalidArgument(os.str());
  };
  if (!std::isfinite(p.eps) || p.eps <= 0) return bad("eps", p.eps, "finite, > 0");
  if (!std::isfinite(p.r1) || p.r1 <= 0) return bad("r1", p.r1, "finite, > 0");
  // g(Omega) = r1 (Omega + r2) drives u, the stand-in for the potential
  // energy (u* = g / (1 + v*^2)): it must not be negative for Omega >= 0.
  if (!std::isfinite(p.r2) || p.r2 < 0)
    return bad("r2", p.r2, "finite, >= 0 rpm, so that g(Omega) >= 0 for Omega >= 0");
  if (!std::isfinite(p.k) || p.k <= 0) return bad("k", p.k, "finite, > 0");
  return Status::Ok();
}

double ForcingF(double amplitude_um, const SelkovParams& p) {
  if (amplitude_um <= 0) return 0.0;
  return std::pow(amplitude_um, p.k);
}

double RotationG(double omega_rpm, const SelkovParams& p) { return p.r1 * (omega_rpm + p.r2); }

double HopfFunction(double f, double g, double eps) {
  const double v = f + g;
  const double w = 1.0 + v * v;
  return 2.0 * v * g - w * (1.0 + eps * w);
}

FixedPoint ComputeFixedPoint(double amplitude_um, double omega_rpm, const SelkovParams& p) {
  FixedPoint fp;
  const double f = ForcingF(amplitude_um, p);
  const double g = RotationG(omega_rpm, p);
  fp.v = f + g;
  const double w = 1.0 + fp.v * fp.v;
  fp.u = g / w;
  fp.trace = 2.0 * fp.u * fp.v - 1.0 - p.eps * w;
  fp.determinant = p.eps * w;
  fp.unstable = fp.trace > 0;
  return fp;
}

SelkovState SelkovRhs(const SelkovState& s, double f, double g, double eps) {
  const double q = (1.0 + s.v * s.v) * s.u;
  return {eps * (g - q), f - s.v + q};
}

SelkovState Rk4Step(const SelkovState& s, double f, double g, double eps, double dt) {
  const SelkovState k1 = SelkovRhs(s, f, g, eps);
  const SelkovState k2 = SelkovRhs({s.u + 0.5 * dt * k1.u, s.v + 0.5 * dt * k1.v}, f, g, eps);
  const SelkovState k3 = SelkovRhs({s.u + 0.5 * dt * k2.u, s.v + 0.5 * dt * k2.v}, f, g, eps);
  const SelkovState k4 = SelkovRhs({s.u + dt * k3.u, s.v + dt * k3.v}, f, g, eps);
  return {s.u + dt / 6.0 * (k1.u + 2.0 * k2.u + 2.0 * k3.u + k4.u),
          s.v + dt / 6.0 * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v)};
}

StatusOr<Trajectory> IntegrateSelkov(double amplitude_um, double omega_rpm, const SelkovParams& p,
                                     const IntegrationOptions& opt) {
  DRUM_RETURN_IF_ERROR(ValidateSelkovParams(p));
  if (!std::isfinite(amplitude_um) || amplitude_um < 0) {
    return Status::InvalidArgument("amplitude A must be finite and >= 0 um");
  }
  if (!std::isfinite(omega_rpm)) return Status::InvalidArgument("Omega must be finite (rpm)");
  if (!std::isfinite(opt.t_end) || opt.t_end <= 0) {
    return Status::InvalidArgument("t_end must be finite and > 0");
  }
  if (!std::isfinite(opt.dt) || opt.dt <= 0 || opt.dt > opt.t_end) {
    return Status::InvalidArgument("dt must be in (0, t_end]");
  }
  if (!std::isfinite(opt.u0) || !std::isfinite(opt.v0)) {
    return Status::InvalidArgument("u0 and v0 must be finite");
  }
  if (opt.output_every < 1) return Status::InvalidArgument("output_every must be >= 1");
  const double steps_d = std::ceil(opt.t_end / opt.dt - 1e-9);
  if (steps_d * (opt.estimate_error ? 3 : 1) > kMaxSteps) {
    return Status::InvalidArgument("t_end/dt is too large (more than 5e7 RK4 steps)");
  }
  const long steps = static_cast<long>(steps_d);
  // The last step is shortened so the series ends exactly at t_end.
  const double last_dt = opt.t_end - (steps - 1) * opt.dt;

  const double f = ForcingF(amplitude_um, p);
  const double g = RotationG(omega_rpm, p);
  Trajectory out;
  out.error_estimate = std::numeric_limits<double>::quiet_NaN();
  SelkovState coarse{opt.u0, opt.v0};
  SelkovState fine = coarse;
  double max_diff = 0;
  auto record = [&](double t, const SelkovState& s) {
    out.t.push_back(t);
    out.u.push_back(s.u);
    out.v.push_back(s.v);
  };
  record(0.0, opt.estimate_error ? fine : coarse);
  for (long i = 0; i < steps; ++i) {
    const double h = (i == steps - 1) ? last_dt : opt.dt;
    coarse = Rk4Step(coarse, f, g, p.eps, h);
    if (opt.estimate_error) {
      fine = Rk4Step(fine, f, g, p.eps, 0.5 * h);
      fine = Rk4Step(fine, f, g, p.eps, 0.5 * h);
      max_diff = std::max({max_diff, std::abs(coarse.u - fine.u), std::abs(coarse.v - fine.v)});
    }
    const SelkovState& s = opt.estimate_error ? fine : coarse;
    if (!std::isfinite(s.u) || !std::isfinite(s.v) || !std::isfinite(coarse.u) ||
        !std::isfinite(coarse.v)) {
      std::ostringstream os;
      os << "the model state became non-finite at t = " << (i + 1) * opt.dt << "; reduce dt";
      return Status::Diverged(os.str());
    }
    if ((i + 1) % opt.output_every == 0 || i == steps - 1) {
      record(i == steps - 1 ? opt.t_end : (i + 1) * opt.dt, s);
    }
  }
  if (opt.estimate_error) out.error_estimate = max_diff / 15.0;
  return out;
}

StatusOr<HopfCrossings> FindHopfCrossings(double amplitude_um, const SelkovParams& p) {
  DRUM_RETURN_IF_ERROR(ValidateSelkovParams(p));
  if (!std::isfinite(amplitude_um) || amplitude_um < 0) {
    return Status::InvalidArgument("amplitude A must be finite and >= 0 um");
  }
  HopfCrossings out;
  out.amplitude_um = amplitude_um;
  const double f = ForcingF(amplitude_um, p);
  const double g_lo = RotationG(0.0, p);
  const double g_hi = 1.0 / std::sqrt(p.eps);
  if (g_lo >= g_hi) return out;  // H < 0 for every Omega >= 0
  auto h = [&](double g) { return HopfFunction(f, g, p.eps); };
  const double step = (g_hi - g_lo) / kScanIntervals;
  double prev_g = g_lo;
  double prev_h = h(g_lo);
  bool in_discrete = prev_h > 0;
  double range_start = 0.0;
  auto omega_of = [&](double g) { return std::max(0.0, g / p.r1 - p.r2); };
  for (int i = 1; i <= kScanIntervals; ++i) {
    const double gi = (i == kScanIntervals) ? g_hi : g_lo + i * step;
    const double hi = h(gi);
    if ((hi > 0) != (prev_h > 0)) {
      const double root = Bisect(h, prev_g, gi);
      const double omega = omega_of(root);
      out.crossings_rpm.push_back(omega);
      if (hi > 0) {
        range_start = omega;
        in_discrete = true;
      } else {
        out.discrete_ranges_rpm.emplace_back(range_start, omega);
        in_discrete = false;
      }
    }
    prev_g = gi;
    prev_h = hi;
  }
  // H(g_hi) < 0 by construction, so every range is closed; guard anyway.
  if (in_discrete) out.discrete_ranges_rpm.emplace_back(range_start, omega_of(g_hi));
  if (out.discrete_ranges_rpm.empty()) {
    // A band thinner than the scan (near the fold): look at the maximum of H directly,
    // the same test MaxDiscreteAmplitude uses, so the two always agree.
    const auto [g_star, h_max] = MaxHopfOnRange(f, p.eps, g_lo, g_hi);
    if (h_max > 0) {
      double start = 0.0;
      if (h(g_lo) <= 0) {
        start = omega_of(Bisect(h, g_lo, g_star));
        out.crossings_rpm.push_back(start);
      }
      const double end = omega_of(Bisect(h, g_star, g_hi));
      out.crossings_rpm.push_back(end);
      out.discrete_ranges_rpm.emplace_back(start, end);
    }
  }
  if (!out.discrete_ranges_rpm.empty()) {
    out.omega_c_upper_rpm = out.discrete_ranges_rpm.back().second;
    if (out.discrete_ranges_rpm.front().first > 0) {
      out.omega_c_lower_rpm = out.discrete_ranges_rpm.front().first;
    }
  }
  return out;
}

StatusOr<double> MaxDiscreteAmplitude(const SelkovParams& p) {
  DRUM_RETURN_IF_ERROR(ValidateSelkovParams(p));
  const double g_lo = RotationG(0.0, p);
  const double g_hi = 1.0 / std::sqrt(p.eps);
  if (g_lo >= g_hi) return 0.0;
  auto discrete_somewhere = [&](double a) {
    return MaxHopfOnRange(ForcingF(a, p), p.eps, g_lo, g_hi).second > 0;
  };
  if (!discrete_somewhere(0.0)) return 0.0;
  // f >= v* >= 1/sqrt(eps) makes H < 0 everywhere: A^k = 1/sqrt(eps) bounds A_max.
  double hi = std::pow(g_hi, 1.0 / p.k) * 1.01 + 1e-12;
  double lo = 0.0;
  while (discrete_somewhere(hi)) hi *= 2.0;  // defensive; the bound above holds
  for (int i = 0; i < 200 && (hi - lo) > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (discrete_somewhere(mid)) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

StatusOr<UpperHopfRoot> FindUpperHopfRoot(double amplitude_um, const SelkovParams& p) {
  DRUM_RETURN_IF_ERROR(ValidateSelkovParams(p));
  if (!std::isfinite(amplitude_um) || amplitude_um < 0) {
    return Status::InvalidArgument("amplitude A must be finite and >= 0 um");
  }
  const double f = ForcingF(amplitude_um, p);
  const double g_hi = 1.0 / std::sqrt(p.eps);
  auto h = [&](double g) { return HopfFunction(f, g, p.eps); };
  const auto [g_star, h_max] = MaxHopfOnRange(f, p.eps, 0.0, g_hi);
  UpperHopfRoot root;
  if (h_max <= 0) {
    root.g = g_star;
    root.fall_rpm = h_max;
    root.past_fold = true;
    return root;
  }
  // The largest root lies in (g_star, g_hi): scan downwards from g_hi for the first
  // point with H > 0 (at worst g_star itself) and bisect the bracket above it.
  const double step = g_hi / kScanIntervals;
  double above = g_hi;
  for (int i = kScanIntervals - 1; i >= 0; --i) {
    const double g = std::max(g_star, i * step);
    if (h(g) > 0) {
      root.g = Bisect(h, g, above);
      return root;
    }
    above = g;
    if (g <= g_star) break;
  }
  root.g = Bisect(h, g_star, above);
  return root;
}

StatusOr<double> UpperCriticalOmegaExtended(double amplitude_um, const SelkovParams& p) {
  StatusOr<UpperHopfRoot> root = FindUpperHopfRoot(amplitude_um, p);
  if (!root.ok()) return root.status();
  return root->g / p.r1 - p.r2 + root->fall_rpm;
}

StatusOr<std::optional<double>> UpperCriticalOmegaIfAny(double amplitude_um,
                                                        const SelkovParams& p) {
  StatusOr<UpperHopfRoot> root = FindUpperHopfRoot(amplitude_um, p);
  if (!root.ok()) return root.status();
  if (root->past_fold) return std::optional<double>();
  return std::optional<double>(root->g / p.r1 - p.r2);
}

}  // namespace drum::analysis
