// drumsim's client subcommands of drumsimd: submit, watch, get, list, cancel,
// export (docs/service.md, "Client").
//
// Errors and exit codes: client/cli_errors.h (0 success; for watch, wait and
// submit --watch/--wait: the run SUCCEEDED).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "client/commands.h"
#include "client/drum_client.h"
#include "client/live_view.h"
#include "client/run_view.h"
#include "client/sample_csv.h"
#include "client/scene_input.h"
#include "client/service_cli.h"
#include "client/table_output.h"
#include "convert/progress_conversion.h"
#include "convert/sample_conversion.h"

namespace drum::client {

namespace {

StatusOr<drum::v1::RunState> ParseStateName(std::string name) {
  for (char& c : name) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  drum::v1::RunState state;
  if (drum::v1::RunState_Parse("RUN_STATE_" + name, &state) &&
      state != drum::v1::RUN_STATE_UNSPECIFIED) {
    return state;
  }
  return Status::InvalidArgument("--state " + name +
                                 ": expected QUEUED, RUNNING, SUCCEEDED, FAILED or CANCELLED");
}

// Follows a run; `quiet` prints nothing per event (submit --wait). Returns the
// exit code.
int FollowRun(DrumClient& client, const std::string& run_id, int64_t from_index, bool quiet,
              bool headers) {
  drum::v1::WatchRunRequest request;
  request.set_run_id(run_id);
  request.set_from_index(from_index);
  const bool tty = !quiet && isatty(STDOUT_FILENO) == 1;
  double planned_end = 0;
  std::string title = run_id;
  if (tty) {
    StatusOr<drum::v1::Run> run = client.GetRun(run_id);
    if (run.ok()) {
      planned_end = PlannedDuration(run->scene_json());
      if (!run->name().empty()) title = run->name() + " (" + run_id + ")";
    }
  }
  LiveView view(stdout, tty, title, planned_end, headers);
  int64_t next = from_index;
  StatusOr<drum::v1::Run> final_run =
      client.WatchRun(request, [&](const drum::v1::WatchRunResponse& e) {
        if (e.has_sample()) {
          next = e.sample().index() + 1;
          if (!quiet) view.OnSample(SampleFromProto(e.sample()));
        } else if (e.has_progress() && !quiet) {
          view.OnProgress(ProgressFromProto(e.progress()));
        }
        return true;
      });
  view.Finish();
  if (!final_run.ok()) {
    const int code = Fail(final_run.status());
    PrintHint("resume with: drumsim watch " + run_id + " --from " + std::to_string(next));
    return code;
  }
  const drum::v1::Run& run = *final_run;
  std::fprintf(quiet ? stdout : stderr, "run %s %s%s%s\n", run.id().c_str(),
               StateName(run.state()).c_str(), run.failure_reason().empty() ? "" : ": ",
               run.failure_reason().c_str());
  return ExitCodeForRun(run.state());
}

// `export --particles FILE --snapshots DIR`: the run's files from the daemon
// (ListRunFiles, ReadRunFile). A file is written to FILE.part first and renamed
// when complete, so an interrupted export leaves no truncated file behind.
Status ExportRunFiles(DrumClient& client, const std::string& id, const std::string& particles,
                      const std::string& snapshots) {
  StatusOr<drum::v1::ListRunFilesResponse> files = client.ListRunFiles(id);
  if (!files.ok()) return files.status();
  auto download = [&](const std::string& name, const std::string& path) -> Status {
    const std::string part = path + ".part";
    std::ofstream out(part, std::ios::binary);
    if (!out) return Status::Unavailable("cannot write " + part);
    StatusOr<int64_t> bytes = client.DownloadRunFile(id, name, out);
    out.close();
    if (!bytes.ok() || !out) {
      std::remove(part.c_str());
      return bytes.ok() ? Status::Unavailable("cannot write " + path) : bytes.status();
    }
    if (std::rename(part.c_str(), path.c_str()) != 0) {
      return Status::Unavailable("cannot rename " + part + " to " + path);
    }
    std::fprintf(stderr, "%s: %lld bytes\n", path.c_str(), static_cast<long long>(*bytes));
    return Status::Ok();
  };
  if (!particles.empty()) {
    bool listed = false;
    for (const auto& f : files->files()) listed = listed || f.name() == "particles.csv";
    if (!listed) {
      return Status::NotFound("run " + id +
                              " has no particles.csv on the daemon (only runs that SUCCEEDED "
                              "have one, and only those run by a daemon of this version)");
    }
    DRUM_RETURN_IF_ERROR(download("particles.csv", particles));
  }
  if (!snapshots.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(snapshots, ec);
    if (ec) return Status::Unavailable("--snapshots " + snapshots + ": " + ec.message());
    int copied = 0;
    for (const auto& f : files->files()) {
      if (f.name() == "particles.csv") continue;
      DRUM_RETURN_IF_ERROR(download(f.name(), snapshots + "/" + f.name()));
      ++copied;
    }
    if (copied == 0) {
      return Status::NotFound("run " + id +
                              " has no snapshots (its scene has output.snapshot_interval = 0)");
    }
  }
  return Status::Ok();
}

}  // namespace

StatusOr<drum::v1::Run> ReadStoredSamples(
    DrumClient& client, const std::string& id,
    const std::function<void(const drum::v1::Sample&)>& on_sample) {
  drum::v1::WatchRunRequest request;
  request.set_run_id(id);
  request.set_stored_only(true);
  return client.WatchRun(request, [&](const drum::v1::WatchRunResponse& e) {
    if (e.has_sample()) on_sample(e.sample());
    return true;
  });
}

StatusOr<drum::v1::Run> WriteStoredSamplesCsv(DrumClient& client, const std::string& id,
                                              std::FILE* out) {
  // The header goes out with the first sample, or at the end of a run without
  // samples: an unknown run (NOT_FOUND) leaves stdout empty. Each row names its
  // run and the build that computed it (known once the run has its summary;
  // "" before).
  StatusOr<drum::v1::Run> before = client.GetRun(id);
  if (!before.ok()) return before.status();
  const std::string tail = "," + id + "," + before->summary().build_version();
  bool header = false;
  auto write_header = [&] {
    if (!header) std::fprintf(out, "%s,run_id,build_version\n", SampleCsvHeader().c_str());
    header = true;
  };
  StatusOr<drum::v1::Run> run = ReadStoredSamples(client, id, [&](const drum::v1::Sample& s) {
    write_header();
    std::fprintf(out, "%s%s\n", SampleRow(SampleFromProto(s)).c_str(), tail.c_str());
  });
  if (run.ok()) write_header();
  std::fflush(out);
  return run;
}

namespace {

// `drumsim submit`: queue a run (and --watch or --wait it).
void AddSubmitCommand(CLI::App& app, int* exit_code) {
  auto* sub =
      app.add_subcommand("submit", "queue a run on drumsimd; prints its id on the first line");
  auto common = std::make_shared<Common>();
  struct Args {
    std::string scene_file, request_id, preset, name;
    std::vector<std::string> sets;
    bool watch = false, wait = false;
  };
  auto args = std::make_shared<Args>();
  AddCommon(sub, common);
  sub->add_option("--scene", args->scene_file, "scene JSON file (docs/scene.md)");
  sub->add_option("--set", args->sets, "override a scene key: key.path=value (repeatable)");
  sub->add_option("--preset", args->preset, kScenePresetHelp)->check(CLI::IsMember({"study"}));
  sub->add_option("--request-id", args->request_id,
                  "idempotency key: a retry returns the same run");
  sub->add_option("--name", args->name,
                  "a label for the run (sbatch --job-name), shown by get and list and matched "
                  "by list --name; at most 128 bytes, not unique");
  auto* watch = sub->add_flag("--watch", args->watch, "follow the run live until it ends");
  sub->add_flag("--wait", args->wait, "wait silently until the run ends")->excludes(watch);
  sub->callback([common, args, exit_code] {
    StatusOr<nlohmann::json> scene = LoadSceneJson(args->scene_file, args->sets, args->preset);
    if (!scene.ok()) {
      *exit_code = Fail(scene.status());
      return;
    }
    drum::v1::CreateRunRequest request;
    request.set_view(drum::v1::RUN_VIEW_BASIC);  // the reply need not repeat the scene
    request.set_scene_json(scene->dump());
    request.set_request_id(args->request_id);
    request.set_name(args->name);
    DrumClient client(common->ClientOptions());
    StatusOr<drum::v1::Run> run = client.CreateRun(request);
    if (!run.ok()) {
      *exit_code = Fail(run.status());
      return;
    }
    std::printf("%s\n", run->id().c_str());
    std::fflush(stdout);
    *exit_code = (args->watch || args->wait)
                     ? FollowRun(client, run->id(), 0, args->wait, /*headers=*/true)
                     : kExitOk;
  });
}

// `drumsim watch ID`: follow a run live.
void AddWatchCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand(
      "watch", "follow a run live; exit 0 if it SUCCEEDED (3 failed, 4 cancelled)");
  auto common = std::make_shared<Common>();
  auto id = std::make_shared<std::string>();
  auto from = std::make_shared<int64_t>(0);
  auto no_headers = std::make_shared<bool>(false);
  AddCommon(sub, common);
  sub->add_option("id", *id, "run id")->required();
  sub->add_option("--from", *from, "first sample index (default 0)")->check(CLI::NonNegativeNumber);
  sub->add_flag("--no-headers", *no_headers,
                "piped: leave out the header line naming the columns and units");
  sub->callback([common, id, from, no_headers, exit_code] {
    DrumClient client(common->ClientOptions());
    *exit_code = FollowRun(client, *id, *from, /*quiet=*/false, !*no_headers);
  });
}

// `drumsim get ID`: show a run.
void AddGetCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand(
      "get",
      "show a run: -o text (key: value), wide (and its forcing, Omega, particles, "
      "elapsed time, sweep), csv (the row of list -o csv) or json");
  auto common = std::make_shared<Common>();
  auto id = std::make_shared<std::string>();
  auto output = std::make_shared<OutputOptions>();
  AddCommon(sub, common);
  sub->add_option("id", *id, "run id")->required();
  AddOutputOptions(sub, output.get());
  sub->callback([common, id, output, exit_code] {
    if (Status s = CheckNoHeaders(*output, /*text_is_table=*/false); !s.ok()) {
      *exit_code = Fail(s);
      return;
    }
    DrumClient client(common->ClientOptions());
    StatusOr<drum::v1::Run> run = client.GetRun(*id);
    if (!run.ok()) {
      *exit_code = Fail(run.status());
      return;
    }
    switch (output->Format()) {
      case OutputFormat::kJson:
        std::printf("%s\n", RunToJson(*run).dump(2).c_str());
        break;
      case OutputFormat::kCsv:
        std::fputs(RunTable({*run}).Render(OutputFormat::kCsv, !output->no_headers).c_str(),
                   stdout);
        break;
      default:
        PrintRunText(*run, output->Format() == OutputFormat::kWide);
    }
    *exit_code = kExitOk;
  });
}

// `drumsim list`: runs, newest first.
void AddListCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand("list", "list runs, newest first");
  auto common = std::make_shared<Common>();
  auto state = std::make_shared<std::string>();
  auto name = std::make_shared<std::string>();
  auto limit = std::make_shared<int>(20);
  auto output = std::make_shared<OutputOptions>();
  AddCommon(sub, common);
  sub->add_option("--state", *state,
                  "only runs in this state (QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED)");
  sub->add_option("--name", *name,
                  "only runs with this name; a trailing * matches the names that start with "
                  "the rest (quote it: --name 'mysweep/*' lists a sweep's points)");
  sub->add_option("--limit", *limit, "at most this many runs (default 20)")
      ->check(CLI::PositiveNumber);
  AddOutputOptions(sub, output.get());
  sub->callback([common, state, name, limit, output, exit_code] {
    if (Status s = CheckNoHeaders(*output, /*text_is_table=*/true); !s.ok()) {
      *exit_code = Fail(s);
      return;
    }
    drum::v1::ListRunsRequest request;
    request.set_name(*name);
    // wide and csv read the forcing, Omega and particles from the resolved scene.
    const OutputFormat format = output->Format();
    if (format == OutputFormat::kWide || format == OutputFormat::kCsv) {
      request.set_view(drum::v1::RUN_VIEW_FULL);
    }
    if (!state->empty()) {
      StatusOr<drum::v1::RunState> s = ParseStateName(*state);
      if (!s.ok()) {
        *exit_code = Fail(s.status());
        return;
      }
      request.set_state(*s);
    }
    DrumClient client(common->ClientOptions());
    std::vector<drum::v1::Run> runs;
    while (static_cast<int>(runs.size()) < *limit) {
      request.set_page_size(std::min(*limit - static_cast<int>(runs.size()), 1000));
      StatusOr<drum::v1::ListRunsResponse> page = client.ListRuns(request);
      if (!page.ok()) {
        *exit_code = Fail(page.status());
        return;
      }
      for (const auto& r : page->runs()) runs.push_back(r);
      if (page->next_page_token().empty()) break;
      request.set_page_token(page->next_page_token());
    }
    if (format == OutputFormat::kJson) {
      nlohmann::json list = nlohmann::json::array();
      for (const auto& r : runs) list.push_back(RunToJson(r));
      std::printf("%s\n", list.dump(2).c_str());
    } else {
      std::fputs(RunTable(runs).Render(format, !output->no_headers).c_str(), stdout);
    }
    *exit_code = kExitOk;
  });
}

// `drumsim cancel ID...`.
void AddCancelCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand(
      "cancel",
      "cancel queued or running runs (idempotent); exit 0 if every cancel was accepted, else the "
      "highest exit code of the failed ones");
  auto common = std::make_shared<Common>();
  auto ids = std::make_shared<std::vector<std::string>>();
  AddCommon(sub, common);
  sub->add_option("id", *ids, "run ids")->required();
  sub->callback([common, ids, exit_code] {
    DrumClient client(common->ClientOptions());
    int worst = kExitOk;
    for (const std::string& id : *ids) {
      StatusOr<drum::v1::Run> run = client.CancelRun(id);
      if (!run.ok()) {
        worst = std::max(worst, Fail(run.status()));
        continue;
      }
      std::printf("%s %s\n", run->id().c_str(),
                  run->state() == drum::v1::RUN_STATE_RUNNING ? "CANCELLING"
                                                              : StateName(run->state()).c_str());
    }
    *exit_code = worst;
  });
}

// `drumsim wait ID...`: block until each run is terminal.
void AddWaitCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand(
      "wait",
      "block until each run is terminal (kubectl wait); exit with the worst run's code "
      "(0 all SUCCEEDED, 3 one FAILED, 4 one CANCELLED; 1 on --timeout)");
  auto common = std::make_shared<Common>();
  auto ids = std::make_shared<std::vector<std::string>>();
  auto timeout = std::make_shared<double>(0);
  AddCommon(sub, common, /*request_timeout=*/false);
  sub->add_option("id", *ids, "run ids")->required();
  sub->add_option("--timeout", *timeout,
                  "give up after this many seconds (default: wait as long as it takes)")
      ->check(TimeoutSeconds());
  sub->callback([common, ids, timeout, exit_code] {
    DrumClient client(common->ClientOptions());
    const auto start = std::chrono::steady_clock::now();
    int worst = kExitOk;
    for (const std::string& id : *ids) {
      while (true) {
        StatusOr<drum::v1::Run> run = client.GetRun(id, drum::v1::RUN_VIEW_BASIC);
        if (!run.ok()) {
          worst = std::max(worst, Fail(run.status()));
          break;
        }
        if (IsTerminalState(run->state())) {
          std::printf("%s %s\n", id.c_str(), StateName(run->state()).c_str());
          std::fflush(stdout);
          worst = std::max(worst, ExitCodeForRun(run->state()));
          break;
        }
        const double waited =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (*timeout > 0 && waited >= *timeout) {
          char after[32];
          std::snprintf(after, sizeof after, "%g", *timeout);
          const int code =
              Fail(Status::Unavailable("wait: run " + id + " is still " + StateName(run->state()) +
                                       " after --timeout " + after + " s"));
          *exit_code = std::max(worst, code);
          return;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
      }
    }
    *exit_code = worst;
  });
}

// `drumsim export ID`: stored samples as CSV, or the run's files.
void AddExportCommand(CLI::App& app, int* exit_code) {
  auto* sub =
      app.add_subcommand("export",
                         "print a run's stored samples as CSV, or fetch its final particle state "
                         "(--particles) and ParaView snapshots (--snapshots) from the daemon");
  auto common = std::make_shared<Common>();
  auto id = std::make_shared<std::string>();
  auto particles = std::make_shared<std::string>();
  auto snapshots = std::make_shared<std::string>();
  AddCommon(sub, common);
  sub->add_option("id", *id, "run id")->required();
  sub->add_option("--particles", *particles,
                  "write the run's final particle state (particles.csv: id,x,y,z,vx,vy,vz,wx,wy,"
                  "wz in m, m/s, rad/s; runs that SUCCEEDED) to FILE instead of printing samples");
  sub->add_option("--snapshots", *snapshots,
                  "copy the run's ParaView series (snapshots.pvd, snapshot_*.vtp, drum_*.vtp) "
                  "into DIR (created) instead of printing samples");
  sub->callback([common, id, particles, snapshots, exit_code] {
    DrumClient client(common->ClientOptions());
    if (particles->empty() && snapshots->empty()) {
      StatusOr<drum::v1::Run> run = WriteStoredSamplesCsv(client, *id, stdout);
      *exit_code = run.ok() ? kExitOk : Fail(run.status());
      return;
    }
    Status st = ExportRunFiles(client, *id, *particles, *snapshots);
    *exit_code = st.ok() ? kExitOk : Fail(st);
  });
}

}  // namespace

void AddServiceCommands(CLI::App& app, int* exit_code) {
  AddSweepCommands(app, exit_code);  // sweep ... (client/sweep_commands.cc)
  AddTokenCommands(app, exit_code);  // token create (client/token_commands.cc)
  AddSubmitCommand(app, exit_code);
  AddWatchCommand(app, exit_code);
  AddGetCommand(app, exit_code);
  AddListCommand(app, exit_code);
  AddCancelCommand(app, exit_code);
  AddWaitCommand(app, exit_code);
  AddExportCommand(app, exit_code);
}

}  // namespace drum::client
