// drumsim-sweep-bench: one sweep through a running drumsimd, timed from the
// client's side. It creates the sweep, watches every point's run from index 0
// (one WatchRun stream per point, started at once) and the sweep itself
// (WatchSweep), and prints one JSON object: the wall time from CreateSweep to
// the sweep's final record, and per point the overheads a cluster executor
// adds: submission (CreateSweep) to the point's first sample, and its last
// sample to its forcing's stored Omega_c fit (and to the point's terminal
// state in WatchSweep), with the point's stored Delta K_min as a string of 17
// significant digits, so runs through different executors can be compared bit
// for bit. bench/run-slurm-bench.sh runs it against the local pool and against
// Slurm. Prints figures; never passes or fails on time.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double>(to - from).count();
}

struct PointTimes {
  std::optional<Clock::time_point> first_sample, last_sample, terminal;
  int64_t samples = 0;
};

std::string Exact(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "drumsim-sweep-bench: one sweep through drumsimd, wall time and per-point overheads (JSON)"};
  std::string server = "127.0.0.1:50051";
  std::string scene_file;
  std::vector<std::string> forcings;
  std::vector<double> omegas;
  std::string label;
  double timeout = 3600;
  app.add_option("--server", server, "drumsimd address");
  app.add_option("--scene", scene_file, "the base scene (JSON file)")->required();
  app.add_option("--forcing", forcings, "A_um:f_Hz (repeatable)")->required();
  app.add_option("--omega", omegas, "rpm (repeatable)")->required();
  app.add_option("--label", label, "a name for this run of the benchmark, echoed in the output");
  app.add_option("--timeout", timeout, "s to wait for the sweep at most")
      ->check(CLI::Range(1.0, 86400.0));
  CLI11_PARSE(app, argc, argv);

  std::ifstream in(scene_file);
  std::stringstream text;
  text << in.rdbuf();
  if (!in) {
    std::fprintf(stderr, "--scene %s: cannot read the file\n", scene_file.c_str());
    return 2;
  }
  drum::v1::CreateSweepRequest request;
  request.set_scene_json(text.str());
  for (const std::string& f : forcings) {
    const size_t colon = f.find(':');
    if (colon == std::string::npos) {
      std::fprintf(stderr, "--forcing %s: expected A_um:f_Hz\n", f.c_str());
      return 2;
    }
    drum::v1::Forcing* forcing = request.add_forcings();
    forcing->set_amplitude(std::stod(f.substr(0, colon)) * 1e-6);
    forcing->set_frequency(std::stod(f.substr(colon + 1)));
  }
  for (double w : omegas) request.add_omega_rpm(w);

  drum::client::DrumClient::Options opts;
  opts.server = server;
  drum::client::DrumClient client(opts);
  const auto submitted = Clock::now();
  drum::StatusOr<drum::v1::Sweep> created = client.CreateSweep(request);
  if (!created.ok()) {
    std::fprintf(stderr, "CreateSweep: %s\n", created.status().ToString().c_str());
    return 1;
  }
  const int n = created->points_size();
  std::vector<PointTimes> times(n);
  std::mutex mu;
  std::vector<std::thread> watchers;
  for (int p = 0; p < n; ++p) {
    watchers.emplace_back([&, p] {
      drum::client::DrumClient own(opts);
      drum::v1::WatchRunRequest w;
      w.set_run_id(created->points(p).run_id());
      own.WatchRun(
          w,
          [&](const drum::v1::WatchRunResponse& e) {
            if (e.has_sample()) {
              std::lock_guard<std::mutex> lock(mu);
              const auto now = Clock::now();
              if (!times[p].first_sample) times[p].first_sample = now;
              times[p].last_sample = now;
              ++times[p].samples;
            }
            return true;
          },
          timeout);
    });
  }
  std::map<int, Clock::time_point> fit_at;  // forcing index -> first Omega_c fit
  drum::StatusOr<drum::v1::Sweep> final_sweep = client.WatchSweep(
      created->id(),
      [&](const drum::v1::WatchSweepResponse& e) {
        std::lock_guard<std::mutex> lock(mu);
        const auto now = Clock::now();
        if (e.has_omega_c_fit() && fit_at.count(e.omega_c_fit().forcing_index()) == 0) {
          fit_at[e.omega_c_fit().forcing_index()] = now;
        }
        if (e.has_point() && e.point().run_state() >= drum::v1::RUN_STATE_SUCCEEDED &&
            e.point().index() >= 0 && e.point().index() < n && !times[e.point().index()].terminal) {
          times[e.point().index()].terminal = now;
        }
        return true;
      },
      timeout);
  const auto ended = Clock::now();
  for (auto& t : watchers) t.join();
  if (!final_sweep.ok()) {
    std::fprintf(stderr, "WatchSweep: %s\n", final_sweep.status().ToString().c_str());
    return 1;
  }
  nlohmann::json out;
  out["label"] = label;
  out["sweep"] = final_sweep->id();
  out["state"] = drum::v1::RunState_Name(final_sweep->state());
  out["wall_seconds"] = Seconds(submitted, ended);
  for (int p = 0; p < n; ++p) {
    const drum::v1::SweepPoint& point = final_sweep->points(p);
    nlohmann::json j;
    j["index"] = p;
    j["forcing_index"] = point.forcing_index();
    j["omega_rpm"] = point.omega_rpm();
    j["state"] = drum::v1::RunState_Name(point.run_state());
    j["delta_k_min"] = point.has_delta_k_min() ? Exact(point.delta_k_min()) : std::string();
    j["samples"] = times[p].samples;
    drum::StatusOr<drum::v1::Run> run = client.GetRun(point.run_id());
    if (run.ok()) {
      j["slurm_job_id"] = run->slurm_job_id();
      j["engine_wall_seconds"] = run->summary().wall_seconds();
    }
    // Seconds after CreateSweep: the first and last sample, the point stored
    // (terminal in WatchSweep), its forcing's first Omega_c fit.
    if (times[p].first_sample) j["t_first_sample"] = Seconds(submitted, *times[p].first_sample);
    if (times[p].last_sample) j["t_last_sample"] = Seconds(submitted, *times[p].last_sample);
    if (times[p].terminal) j["t_stored"] = Seconds(submitted, *times[p].terminal);
    if (fit_at.count(point.forcing_index()) > 0)
      j["t_fit"] = Seconds(submitted, fit_at[point.forcing_index()]);
    if (times[p].first_sample)
      j["submit_to_first_sample_s"] = Seconds(submitted, *times[p].first_sample);
    if (times[p].last_sample && times[p].terminal) {
      j["last_sample_to_terminal_s"] = Seconds(*times[p].last_sample, *times[p].terminal);
    }
    auto fit = fit_at.find(point.forcing_index());
    if (times[p].last_sample && fit != fit_at.end()) {
      j["last_sample_to_fit_s"] = Seconds(*times[p].last_sample, fit->second);
    }
    out["points"].push_back(j);
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
