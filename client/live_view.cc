#include "client/live_view.h"

#include <algorithm>
#include <cmath>

#include "client/run_view.h"
#include "client/sample_csv.h"

namespace drum::client {

LiveView::LiveView(std::FILE* out, bool terminal, std::string title, double planned_end,
                   bool headers)
    : out_(out),
      terminal_(terminal),
      title_(std::move(title)),
      planned_end_(planned_end),
      headers_(headers && !terminal) {}

std::string LiveView::HeaderLine() {
  std::string line = "#";
  for (const engine::SampleField& f : engine::kSampleFields) {
    line += " ";
    line += f.name;
    if (f.unit != "1") {
      line += "[";
      line += f.unit;
      line += "]";
    }
  }
  return line;
}

void LiveView::OnSample(const engine::Sample& s) {
  last_ = s;
  have_sample_ = true;
  k_.push_back(s.kinetic_translational);
  if (terminal_) {
    Draw(false);
    return;
  }
  if (headers_) {
    std::fprintf(out_, "%s\n", HeaderLine().c_str());
    headers_ = false;
  }
  std::fprintf(out_, "%s\n", SampleRow(s, kWatchLine).c_str());
}

void LiveView::OnProgress(const engine::Progress& p) {
  progress_ = p;
  phase_ = p.phase != nullptr ? p.phase : "";
  progress_.phase = phase_.c_str();
  have_progress_ = true;
  if (terminal_) {
    Draw(false);
    return;
  }
  // Piped: samples show the rotating phase's progress; say something while settling.
  const auto now = std::chrono::steady_clock::now();
  if (phase_ != "settling" || now - last_settling_line_ < std::chrono::seconds(2)) return;
  last_settling_line_ = now;
  std::fprintf(out_, "# settling t=%.3g s of at most %.3g s, %.3g steps/s, ETA <= %s\n", p.sim_time,
               p.end_time, p.steps_per_second, FormatDuration(p.eta_seconds).c_str());
  std::fflush(out_);
}

void LiveView::Finish() {
  if (terminal_) Draw(true);
  std::fflush(out_);
}

void LiveView::Draw(bool force) {
  const auto now = std::chrono::steady_clock::now();
  if (!force && drawn_ && now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  if (drawn_) std::fputs("\x1b[3F", out_);  // back to the first of our 3 lines
  drawn_ = true;

  std::string line = title_ + "  ";
  // Samples are newer than the (throttled) progress reports in the rotating phase.
  const bool rotating = !have_progress_ || phase_ != "settling";
  double t = have_progress_ ? progress_.sim_time : 0;
  const double end = have_progress_ && progress_.end_time > 0 ? progress_.end_time : planned_end_;
  if (rotating && have_sample_) t = std::max(t, last_.time);
  if (!have_progress_ && !have_sample_) {
    line += "waiting for the run to start...";
  } else {
    const double f = end > 0 ? std::clamp(t / end, 0.0, 1.0) : 0.0;
    const int width = 30, filled = static_cast<int>(std::lround(f * width));
    char buf[200];
    std::snprintf(buf, sizeof(buf), "%-8s [%s%s] %5.1f%%  t=%.3g/%.3g s",
                  rotating ? "running" : "settling", std::string(filled, '#').c_str(),
                  std::string(width - filled, '.').c_str(), 100 * f, t, end);
    line += buf;
    if (have_progress_) {
      std::snprintf(buf, sizeof(buf), "  %.3g steps/s  ETA %s%s", progress_.steps_per_second,
                    rotating ? "" : "<= ", FormatDuration(progress_.eta_seconds).c_str());
      line += buf;
    }
  }
  std::fprintf(out_, "\x1b[2K%s\n", line.c_str());
  if (have_sample_) {
    std::fprintf(out_,
                 "\x1b[2Ksample %lld  t=%.4g s  K=%.4e J  Krot=%.4e J  Krigid=%.4e J  U=%.4e J\n",
                 static_cast<long long>(last_.index), last_.time, last_.kinetic_translational,
                 last_.kinetic_rotational, last_.kinetic_rigid, last_.potential);
  } else {
    std::fprintf(out_, "\x1b[2K(no samples yet)\n");
  }
  std::fprintf(out_, "\x1b[2KK(t) %s\n", Sparkline(60).c_str());
  std::fflush(out_);
}

std::string LiveView::Sparkline(size_t width) const {
  static const char* const kBars[] = {"\u2581", "\u2582", "\u2583", "\u2584",
                                      "\u2585", "\u2586", "\u2587", "\u2588"};
  if (k_.empty()) return "";
  const size_t n = std::min(width, k_.size());
  std::vector<double> bins(n, 0.0);
  for (size_t b = 0; b < n; ++b) {
    const size_t lo = b * k_.size() / n, hi = std::max(lo + 1, (b + 1) * k_.size() / n);
    double sum = 0;
    for (size_t i = lo; i < hi; ++i) sum += k_[i];
    bins[b] = sum / static_cast<double>(hi - lo);
  }
  const auto [mn, mx] = std::minmax_element(bins.begin(), bins.end());
  std::string out;
  for (double v : bins) {
    const int level = *mx > *mn ? static_cast<int>((v - *mn) / (*mx - *mn) * 7.999) : 0;
    out += kBars[std::clamp(level, 0, 7)];
  }
  return out;
}

}  // namespace drum::client
