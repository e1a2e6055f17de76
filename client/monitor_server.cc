// The HTTP side of `drumsim monitor`: routes, sessions and CSRF, the JSON API
// and the Server-Sent Events over client/monitor_feed.h. cpp-httplib (Debian's
// libcpp-httplib-dev) serves HTTP and HTTPS; every handler runs on its thread
// pool and calls the daemon through a DrumClient (blocking, thread-safe).
#include "client/monitor_server.h"

#include <arpa/inet.h>
#include <httplib.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "base/mutex.h"
#include "client/kt_plot.h"
#include "client/monitor_assets.h"
#include "client/monitor_feed.h"
#include "client/service_cli.h"
#include "convert/sample_conversion.h"
#include "engine/analysis/selkov_model.h"
#include "engine/run_scene.h"
#include "engine/scene.h"

namespace drum::client {

namespace {

constexpr char kCookieName[] = "drumsim_session";
constexpr char kCsrfHeader[] = "X-Drumsim-CSRF";
// A reader's SSE stream writes at least this often (a comment when there is
// nothing new), so a closed tab is noticed and proxies keep the stream open.
constexpr double kKeepAliveSeconds = 10;

// Splits HOST:PORT ("[::1]:8080" too); false if malformed.
bool SplitListen(const std::string& listen, std::string* host, int* port) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == listen.size()) return false;
  *host = listen.substr(0, colon);
  if (host->front() == '[') {
    if (host->back() != ']') return false;
    *host = host->substr(1, host->size() - 2);
  }
  const std::string p = listen.substr(colon + 1);
  if (p.find_first_not_of("0123456789") != std::string::npos || p.size() > 5) return false;
  *port = std::stoi(p);
  return *port <= 65535;
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  return false;
}

// The host part of a Host header or an Origin's authority.
std::string HostOf(std::string authority) {
  if (!authority.empty() && authority.front() == '[') {
    const size_t close = authority.find(']');
    return close == std::string::npos ? authority : authority.substr(1, close - 1);
  }
  const size_t colon = authority.rfind(':');
  return colon == std::string::npos ? authority : authority.substr(0, colon);
}

std::string RandomHex(size_t bytes) {
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  std::string raw(bytes, '\0');
  urandom.read(raw.data(), static_cast<std::streamsize>(bytes));
  if (!urandom) {
    std::fprintf(stderr, "drumsim: error: INTERNAL: cannot read /dev/urandom\n");
    std::abort();
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (unsigned char c : raw) {
    out += kHex[c >> 4];
    out += kHex[c & 15];
  }
  return out;
}

std::string CookieValue(const httplib::Request& req, const std::string& name) {
  const std::string cookies = req.get_header_value("Cookie");
  size_t pos = 0;
  while (pos < cookies.size()) {
    size_t end = cookies.find(';', pos);
    if (end == std::string::npos) end = cookies.size();
    std::string part = cookies.substr(pos, end - pos);
    const size_t start = part.find_first_not_of(' ');
    part = start == std::string::npos ? "" : part.substr(start);
    if (part.rfind(name + "=", 0) == 0) return part.substr(name.size() + 1);
    pos = end + 1;
  }
  return "";
}

void SendJson(httplib::Response& res, const std::string& json, int status = 200) {
  res.status = status;
  res.set_content(json, "application/json");
}

void SendError(httplib::Response& res, const Status& s) {
  SendJson(res, ErrorJson(s), HttpStatusFor(s));
}

drum::v1::RunState ParseState(const std::string& text) {
  drum::v1::RunState state = drum::v1::RUN_STATE_UNSPECIFIED;
  if (text.empty()) return state;
  if (!drum::v1::RunState_Parse(text, &state)) {
    drum::v1::RunState_Parse("RUN_STATE_" + text, &state);
  }
  return state;
}

const char* ContentTypeOf(const std::string& name) {
  auto ends = [&](const char* suffix) {
    const size_t n = std::strlen(suffix);
    return name.size() >= n && name.compare(name.size() - n, n, suffix) == 0;
  };
  if (ends(".js")) return "text/javascript; charset=utf-8";
  if (ends(".css")) return "text/css; charset=utf-8";
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".svg")) return "image/svg+xml";
  if (ends(".png")) return "image/png";
  return "application/octet-stream";
}

// One browser's identity at the daemon.
struct Session {
  std::string csrf;
  std::shared_ptr<DrumClient> client;
  Mutex mu;
  int can_cancel ABSL_GUARDED_BY(mu) = -1;  // -1 unknown, 0 no, 1 yes
};

class Monitor {
 public:
  explicit Monitor(const MonitorOptions& options) : options_(options) {
    if (!options_.sign_in) {
      local_ = std::make_shared<Session>();
      local_->csrf = RandomHex(16);
      local_->client = std::make_shared<DrumClient>(options_.client);
    }
  }

  void Install(httplib::Server& svr);

 private:
  // Install's routes, by what they serve.
  void InstallPages(httplib::Server& svr);
  void InstallSession(httplib::Server& svr);
  void InstallRuns(httplib::Server& svr);
  void ServeRunList(const httplib::Request& req, httplib::Response& res);
  void ServeRunPlot(const httplib::Request& req, httplib::Response& res);
  void InstallSweeps(httplib::Server& svr);
  void InstallDaemon(httplib::Server& svr);
  // The request's session, or null after answering 401.
  std::shared_ptr<Session> SessionFor(const httplib::Request& req, httplib::Response& res);
  // False after answering 403: a state-changing request without the session's
  // CSRF token or from another origin.
  bool CheckCsrf(const httplib::Request& req, const Session& session, httplib::Response& res);
  bool CanCancel(Session& session);
  std::string SessionJson(Session* session);

  void ServeFeed(const httplib::Request& req, httplib::Response& res, std::shared_ptr<Feed> feed,
                 int64_t from);

  const MonitorOptions options_;
  std::shared_ptr<Session> local_;  // without sign-in: the one identity
  Mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_ ABSL_GUARDED_BY(mu_);
  // Lives as long as the process: the feeds' threads use it.
  FeedHub* hub_ = new FeedHub();
};

std::shared_ptr<Session> Monitor::SessionFor(const httplib::Request& req, httplib::Response& res) {
  if (local_) return local_;
  const std::string id = CookieValue(req, kCookieName);
  {
    MutexLock lock(mu_);
    auto it = sessions_.find(id);
    if (!id.empty() && it != sessions_.end()) return it->second;
  }
  SendError(res, Status::Unauthenticated("sign in with your drumsim token first"));
  return nullptr;
}

bool Monitor::CheckCsrf(const httplib::Request& req, const Session& session,
                        httplib::Response& res) {
  const std::string origin = req.get_header_value("Origin");
  if (!origin.empty()) {
    const size_t scheme = origin.find("://");
    const std::string authority = scheme == std::string::npos ? "" : origin.substr(scheme + 3);
    if (authority != req.get_header_value("Host")) {
      SendError(res,
                Status::PermissionDenied("cross-origin request refused (Origin " + origin + ")"));
      return false;
    }
  }
  if (req.get_header_value(kCsrfHeader) != session.csrf) {
    SendError(res, Status::PermissionDenied(std::string("missing or wrong ") + kCsrfHeader +
                                            " header (the page's CSRF token)"));
    return false;
  }
  return true;
}

// The daemon tells no caller its role; CancelRun of an id that cannot exist
// answers PERMISSION_DENIED to a reader (the role is checked first) and
// NOT_FOUND to a role that may cancel.
bool Monitor::CanCancel(Session& session) {
  {
    MutexLock lock(session.mu);
    if (session.can_cancel >= 0) return session.can_cancel == 1;
  }
  StatusOr<drum::v1::Run> probe = session.client->CancelRun("run-000000000000");
  if (!probe.ok() && probe.status().code() == StatusCode::kUnavailable) return false;
  const bool may = probe.ok() || probe.status().code() != StatusCode::kPermissionDenied;
  MutexLock lock(session.mu);
  session.can_cancel = may ? 1 : 0;
  return may;
}

std::string Monitor::SessionJson(Session* session) {
  nlohmann::json j;
  j["sign_in"] = options_.sign_in;
  j["signed_in"] = session != nullptr;
  j["server"] = options_.client.server;
  j["version"] = engine::BuildVersion();
  if (session != nullptr) {
    j["csrf_token"] = session->csrf;
    j["can_cancel"] = CanCancel(*session);
  }
  return j.dump();
}

void Monitor::ServeFeed(const httplib::Request& req, httplib::Response& res,
                        std::shared_ptr<Feed> feed, int64_t from) {
  if (req.has_header("Last-Event-ID")) {
    const std::string last = req.get_header_value("Last-Event-ID");
    char* end = nullptr;
    const long long v = std::strtoll(last.c_str(), &end, 10);
    if (end != last.c_str() && *end == '\0') from = v + 1;
  }
  struct State {
    std::shared_ptr<Feed> feed;
    int64_t next = 0;
    uint64_t progress_seen = 0;
    bool started = false;
    bool done = false;
  };
  auto state = std::make_shared<State>();
  state->feed = feed;
  state->next = std::max<int64_t>(0, from);
  feed->AddReader();
  res.set_header("Cache-Control", "no-store");
  res.set_header("X-Accel-Buffering", "no");
  res.set_chunked_content_provider(
      "text/event-stream",
      [state](size_t, httplib::DataSink& sink) {
        if (state->done) {
          sink.done();
          return true;
        }
        std::string out;
        if (!state->started) {
          out += "retry: 2000\n\n";
          state->started = true;
        }
        const Feed::Batch b = state->feed->Read(state->next, state->progress_seen,
                                                out.empty() ? kKeepAliveSeconds : 0);
        for (const Feed::Event& e : b.events) {
          out += "id: " + std::to_string(state->next++) + "\nevent: " + e.name +
                 "\ndata: " + e.data + "\n\n";
        }
        if (b.progress) out += "event: progress\ndata: " + b.progress->data + "\n\n";
        state->progress_seen = b.progress_version;
        if (b.final_event) {
          out += "id: " + std::to_string(b.final_id) + "\nevent: " + b.final_event->name +
                 "\ndata: " + b.final_event->data + "\n\n";
          state->done = true;
        }
        if (out.empty()) out = ": keep-alive\n\n";
        if (!sink.write(out.data(), out.size())) return false;
        if (state->done) sink.done();
        return true;
      },
      [state](bool) { state->feed->RemoveReader(); });
}

// The study's model curve Omega_c(A) (the upper Hopf branch) for `p` over
// [0, a_top] um, as [[A, Omega_c], ...] where the model has one.
nlohmann::json ModelCurve(const analysis::SelkovParams& p, double a_top) {
  nlohmann::json points = nlohmann::json::array();
  const int n = 80;
  for (int i = 0; i <= n; ++i) {
    const double a = a_top * i / n;
    StatusOr<analysis::HopfCrossings> c = analysis::FindHopfCrossings(a, p);
    if (c.ok() && c->omega_c_upper_rpm) points.push_back({a, *c->omega_c_upper_rpm});
  }
  return points;
}

StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Internal("cannot read " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void Monitor::Install(httplib::Server& svr) {
  const bool local = !options_.sign_in;
  svr.set_pre_routing_handler([local](const httplib::Request& req, httplib::Response& res) {
    res.set_header("X-Content-Type-Options", "nosniff");
    res.set_header("X-Frame-Options", "DENY");
    res.set_header("Referrer-Policy", "no-referrer");
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; img-src 'self' data: blob:; style-src 'self' "
                   "'unsafe-inline'; frame-ancestors 'none'");
    // Without sign-in anyone who can reach the port acts as the monitor's
    // user: only pages served under a loopback name may call it (a page of
    // another site whose name resolves to 127.0.0.1 must not).
    if (local && !IsLoopbackHost(HostOf(req.get_header_value("Host")))) {
      SendError(res, Status::PermissionDenied("Host " + req.get_header_value("Host") +
                                              " is not a loopback name"));
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });

  InstallPages(svr);
  InstallSession(svr);
  InstallRuns(svr);
  InstallSweeps(svr);
  InstallDaemon(svr);
  svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (res.status == 404 && res.body.empty()) {
      SendError(res, Status::NotFound("no such page or API: " + req.path));
    }
  });
}

// The page (one index.html for every client-side route) and its assets.
void Monitor::InstallPages(httplib::Server& svr) {
  const auto index = [](const httplib::Request&, httplib::Response& res) {
    const MonitorAsset* a = FindMonitorAsset("index.html");
    res.set_content(reinterpret_cast<const char*>(a->data), a->size, "text/html; charset=utf-8");
  };
  for (const char* page :
       {"/", "/runs", R"(/runs/[^/]+)", "/sweeps", R"(/sweeps/[^/]+)", "/daemon", "/sign-in"}) {
    svr.Get(page, index);
  }
  svr.Get(R"(/assets/([A-Za-z0-9._-]+))", [](const httplib::Request& req, httplib::Response& res) {
    const MonitorAsset* a = FindMonitorAsset(req.matches[1]);
    if (a == nullptr || std::string(req.matches[1]) == "index.html") {
      SendError(res, Status::NotFound("no asset " + std::string(req.matches[1])));
      return;
    }
    res.set_header("Cache-Control", "no-cache");
    res.set_content(reinterpret_cast<const char*>(a->data), a->size, ContentTypeOf(req.matches[1]));
  });
}

// /api/v1/session: sign in, who is signed in, sign out.
void Monitor::InstallSession(httplib::Server& svr) {
  svr.Get("/api/v1/session", [this](const httplib::Request& req, httplib::Response& res) {
    std::shared_ptr<Session> s = local_;
    if (!s) {
      MutexLock lock(mu_);
      auto it = sessions_.find(CookieValue(req, kCookieName));
      if (it != sessions_.end()) s = it->second;
    }
    res.set_header("Cache-Control", "no-store");
    SendJson(res, SessionJson(s.get()));
  });
  svr.Post("/api/v1/session", [this](const httplib::Request& req, httplib::Response& res) {
    if (!options_.sign_in) {
      SendError(res, Status::FailedPrecondition(
                         "this monitor has no sign-in: it calls the daemon as the user who "
                         "started it"));
      return;
    }
    // Signing in changes state too: same origin, and JSON (which a form of
    // another site cannot send without the browser asking first).
    const std::string origin = req.get_header_value("Origin");
    if (!origin.empty() &&
        origin.substr(origin.find("://") == std::string::npos ? 0 : origin.find("://") + 3) !=
            req.get_header_value("Host")) {
      SendError(res, Status::PermissionDenied("cross-origin sign-in refused"));
      return;
    }
    if (req.get_header_value("Content-Type").rfind("application/json", 0) != 0) {
      SendError(res, Status::InvalidArgument("sign-in: send {\"token\": ...} as application/json"));
      return;
    }
    const nlohmann::json body = nlohmann::json::parse(req.body, nullptr, false);
    if (!body.is_object() || !body.contains("token") || !body["token"].is_string() ||
        body["token"].get<std::string>().empty()) {
      SendError(res, Status::InvalidArgument("sign-in: token: a non-empty string is required"));
      return;
    }
    DrumClient::Options o = options_.client;
    o.token = body["token"].get<std::string>();
    auto client = std::make_shared<DrumClient>(o);
    drum::v1::ListRunsRequest probe;
    probe.set_page_size(1);
    StatusOr<drum::v1::ListRunsResponse> check = client->ListRuns(probe);
    if (!check.ok()) {
      SendError(res, check.status());
      return;
    }
    auto session = std::make_shared<Session>();
    session->csrf = RandomHex(16);
    session->client = client;
    const std::string id = RandomHex(32);
    {
      MutexLock lock(mu_);
      sessions_[id] = session;
    }
    std::string cookie =
        std::string(kCookieName) + "=" + id + "; Path=/; HttpOnly; SameSite=Strict";
    if (!options_.tls_cert.empty()) cookie += "; Secure";
    res.set_header("Set-Cookie", cookie);
    res.set_header("Cache-Control", "no-store");
    SendJson(res, SessionJson(session.get()));
  });
  svr.Delete("/api/v1/session", [this](const httplib::Request& req, httplib::Response& res) {
    std::shared_ptr<Session> s = SessionFor(req, res);
    if (!s || !CheckCsrf(req, *s, res)) return;
    if (!local_) {
      MutexLock lock(mu_);
      sessions_.erase(CookieValue(req, kCookieName));
    }
    res.set_header("Set-Cookie", std::string(kCookieName) +
                                     "=; Path=/; Max-Age=0; HttpOnly; SameSite=Strict" +
                                     (options_.tls_cert.empty() ? "" : "; Secure"));
    SendJson(res, "{}");
  });
}

// /api/v1/runs: the list, one run, cancel, its samples (JSON, CSV) and its plot.
void Monitor::InstallRuns(httplib::Server& svr) {
  svr.Get("/api/v1/runs",
          [this](const httplib::Request& req, httplib::Response& res) { ServeRunList(req, res); });
  svr.Get(R"(/api/v1/runs/(run-[0-9a-f]+))",
          [this](const httplib::Request& req, httplib::Response& res) {
            std::shared_ptr<Session> s = SessionFor(req, res);
            if (!s) return;
            StatusOr<drum::v1::Run> run = s->client->GetRun(req.matches[1]);
            if (!run.ok()) return SendError(res, run.status());
            SendJson(res, ProtoJson(*run));
          });
  svr.Post(R"(/api/v1/runs/(run-[0-9a-f]+):cancel)",
           [this](const httplib::Request& req, httplib::Response& res) {
             std::shared_ptr<Session> s = SessionFor(req, res);
             if (!s || !CheckCsrf(req, *s, res)) return;
             StatusOr<drum::v1::Run> run = s->client->CancelRun(req.matches[1]);
             if (!run.ok()) return SendError(res, run.status());
             SendJson(res, ProtoJson(*run));
           });
  svr.Get(R"(/api/v1/runs/(run-[0-9a-f]+)/samples)", [this](const httplib::Request& req,
                                                            httplib::Response& res) {
    std::shared_ptr<Session> s = SessionFor(req, res);
    if (!s) return;
    // Every reader is authorized with its own identity before it shares
    // the one stream.
    StatusOr<drum::v1::Run> run = s->client->GetRun(req.matches[1], drum::v1::RUN_VIEW_BASIC);
    if (!run.ok()) return SendError(res, run.status());
    const std::string from = req.get_param_value("from");
    ServeFeed(req, res, hub_->RunFeed(req.matches[1], s->client),
              from.empty() ? 0 : std::atoll(from.c_str()));
  });
  svr.Get(R"(/api/v1/runs/(run-[0-9a-f]+)/samples\.csv)",
          [this](const httplib::Request& req, httplib::Response& res) {
            std::shared_ptr<Session> s = SessionFor(req, res);
            if (!s) return;
            char* buf = nullptr;
            size_t len = 0;
            FILE* mem = open_memstream(&buf, &len);
            StatusOr<drum::v1::Run> run = WriteStoredSamplesCsv(*s->client, req.matches[1], mem);
            std::fclose(mem);
            std::string csv(buf, len);
            std::free(buf);
            if (!run.ok()) return SendError(res, run.status());
            res.set_header("Content-Disposition",
                           "attachment; filename=\"" + std::string(req.matches[1]) + ".csv\"");
            res.set_content(csv, "text/csv");
          });
  svr.Get(R"(/api/v1/runs/(run-[0-9a-f]+)/plot\.(svg|png))",
          [this](const httplib::Request& req, httplib::Response& res) { ServeRunPlot(req, res); });
}

// GET /api/v1/runs: ListRuns with the query's filters; with ?sweep= the sweep's
// points, whatever their names, from the newest 5000 runs.
void Monitor::ServeRunList(const httplib::Request& req, httplib::Response& res) {
  std::shared_ptr<Session> s = SessionFor(req, res);
  if (!s) return;
  drum::v1::ListRunsRequest r;
  r.set_state(ParseState(req.get_param_value("state")));
  r.set_name(req.get_param_value("name"));
  r.set_page_token(req.get_param_value("page_token"));
  if (req.get_param_value("view") == "FULL") r.set_view(drum::v1::RUN_VIEW_FULL);
  const std::string sweep = req.get_param_value("sweep");
  const std::string size = req.get_param_value("page_size");
  r.set_page_size(size.empty() ? 100 : std::atoi(size.c_str()));
  if (sweep.empty()) {
    StatusOr<drum::v1::ListRunsResponse> list = s->client->ListRuns(r);
    if (!list.ok()) return SendError(res, list.status());
    return SendJson(res, ProtoJson(*list));
  }
  // A sweep's points: its runs, whatever their names, from the newest 5000.
  drum::v1::ListRunsResponse out;
  r.set_page_size(1000);
  for (int page = 0; page < 5; ++page) {
    StatusOr<drum::v1::ListRunsResponse> list = s->client->ListRuns(r);
    if (!list.ok()) return SendError(res, list.status());
    for (const drum::v1::Run& run : list->runs()) {
      if (run.sweep_id() == sweep) *out.add_runs() = run;
    }
    if (list->next_page_token().empty()) break;
    r.set_page_token(list->next_page_token());
  }
  SendJson(res, ProtoJson(out));
}

// GET /api/v1/runs/ID/plot.svg|png: the run's K(t) plot (as plot run), made in a
// temp folder.
void Monitor::ServeRunPlot(const httplib::Request& req, httplib::Response& res) {
  std::shared_ptr<Session> s = SessionFor(req, res);
  if (!s) return;
  const std::string id = req.matches[1];
  KtPlotInput plot;
  StatusOr<drum::v1::Run> run = ReadStoredSamples(
      *s->client, id,
      [&](const drum::v1::Sample& sample) { plot.samples.push_back(SampleFromProto(sample)); });
  if (!run.ok()) return SendError(res, run.status());
  if (plot.samples.empty()) {
    return SendError(res, Status::FailedPrecondition("run " + id + " has no samples yet"));
  }
  StatusOr<drum::v1::Run> full = s->client->GetRun(id);
  if (full.ok()) {
    StatusOr<engine::Scene> scene =
        engine::SceneFromJson(nlohmann::json::parse(full->scene_json(), nullptr, false));
    if (scene.ok()) TakeWindowAndScaleFromScene(*scene, &plot);
  }
  plot.label = run->name().empty() ? id : run->name() + " (" + id + ")";
  plot.linear_y = req.get_param_value("scale") == "linear";
  char dir_template[] = "/tmp/drumsim-monitor-XXXXXX";
  const char* dir = mkdtemp(dir_template);
  if (dir == nullptr) return SendError(res, Status::Internal("cannot make a temp folder"));
  std::ostringstream log;
  const std::string prefix = std::string(dir) + "/kt";
  Status st = WriteKtPlot(plot, prefix, log);
  StatusOr<std::string> bytes =
      st.ok() ? ReadFile(prefix + "." + std::string(req.matches[2])) : StatusOr<std::string>(st);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  if (!bytes.ok()) return SendError(res, bytes.status());
  res.set_header("Content-Disposition",
                 "attachment; filename=\"" + id + "_kt." + std::string(req.matches[2]) + "\"");
  res.set_content(*bytes, ContentTypeOf("x." + std::string(req.matches[2])));
}

// /api/v1/sweeps: the list, one sweep, cancel, its events and its model curves.
void Monitor::InstallSweeps(httplib::Server& svr) {
  svr.Get("/api/v1/sweeps", [this](const httplib::Request& req, httplib::Response& res) {
    std::shared_ptr<Session> s = SessionFor(req, res);
    if (!s) return;
    drum::v1::ListSweepsRequest r;
    const std::string size = req.get_param_value("page_size");
    r.set_page_size(size.empty() ? 50 : std::atoi(size.c_str()));
    r.set_page_token(req.get_param_value("page_token"));
    StatusOr<drum::v1::ListSweepsResponse> list = s->client->ListSweeps(r);
    if (!list.ok()) return SendError(res, list.status());
    SendJson(res, ProtoJson(*list));
  });
  svr.Get(R"(/api/v1/sweeps/(sweep-[0-9a-f]+))",
          [this](const httplib::Request& req, httplib::Response& res) {
            std::shared_ptr<Session> s = SessionFor(req, res);
            if (!s) return;
            StatusOr<drum::v1::Sweep> sweep = s->client->GetSweep(req.matches[1]);
            if (!sweep.ok()) return SendError(res, sweep.status());
            SendJson(res, ProtoJson(*sweep));
          });
  svr.Post(R"(/api/v1/sweeps/(sweep-[0-9a-f]+):cancel)",
           [this](const httplib::Request& req, httplib::Response& res) {
             std::shared_ptr<Session> s = SessionFor(req, res);
             if (!s || !CheckCsrf(req, *s, res)) return;
             StatusOr<drum::v1::Sweep> sweep = s->client->CancelSweep(req.matches[1]);
             if (!sweep.ok()) return SendError(res, sweep.status());
             SendJson(res, ProtoJson(*sweep));
           });
  svr.Get(R"(/api/v1/sweeps/(sweep-[0-9a-f]+)/events)",
          [this](const httplib::Request& req, httplib::Response& res) {
            std::shared_ptr<Session> s = SessionFor(req, res);
            if (!s) return;
            StatusOr<drum::v1::Sweep> sweep = s->client->GetSweep(req.matches[1]);
            if (!sweep.ok()) return SendError(res, sweep.status());
            const std::string from = req.get_param_value("from");
            ServeFeed(req, res, hub_->SweepFeed(req.matches[1], s->client),
                      from.empty() ? 0 : std::atoll(from.c_str()));
          });
  // Omega_c(A) of the self-oscillation model: the study's parameters (with the
  // sweep's eps) and, once made, the model fitted to this sweep.
  svr.Get(R"(/api/v1/sweeps/(sweep-[0-9a-f]+)/model)",
          [this](const httplib::Request& req, httplib::Response& res) {
            std::shared_ptr<Session> s = SessionFor(req, res);
            if (!s) return;
            StatusOr<drum::v1::Sweep> sweep = s->client->GetSweep(req.matches[1]);
            if (!sweep.ok()) return SendError(res, sweep.status());
            double a_top = 1.0;
            for (const auto& f : sweep->forcings()) a_top = std::max(a_top, 1.2e6 * f.amplitude());
            analysis::SelkovParams study;
            if (sweep->model_eps() > 0) study.eps = sweep->model_eps();
            nlohmann::json curves = nlohmann::json::array();
            curves.push_back({{"name", "the study's model"},
                              {"eps", study.eps},
                              {"r1", study.r1},
                              {"r2", study.r2},
                              {"k", study.k},
                              {"points", ModelCurve(study, a_top)}});
            const drum::v1::ModelFit& m = sweep->model_fit();
            if (sweep->has_model_fit() && m.error().empty() && m.r1() > 0 && m.k() > 0) {
              analysis::SelkovParams fitted{m.eps(), m.r1(), m.r2(), m.k()};
              curves.push_back({{"name", "model fitted to this sweep"},
                                {"eps", fitted.eps},
                                {"r1", fitted.r1},
                                {"r2", fitted.r2},
                                {"k", fitted.k},
                                {"points", ModelCurve(fitted, a_top)}});
            }
            SendJson(res, nlohmann::json{{"curves", curves}, {"amplitude_max_um", a_top}}.dump());
          });
}

// /api/v1/health and /api/v1/daemon.
void Monitor::InstallDaemon(httplib::Server& svr) {
  svr.Get("/api/v1/health", [this](const httplib::Request& req, httplib::Response& res) {
    std::shared_ptr<Session> s = SessionFor(req, res);
    if (!s) return;
    auto health = s->client->CheckHealth();
    if (!health.ok()) return SendError(res, health.status());
    grpc::health::v1::HealthCheckResponse r;
    r.set_status(*health);
    SendJson(res, ProtoJson(r));
  });
  svr.Get("/api/v1/daemon", [this](const httplib::Request& req, httplib::Response& res) {
    std::shared_ptr<Session> s = SessionFor(req, res);
    if (!s) return;
    nlohmann::json j;
    j["server"] = options_.client.server;
    auto health = s->client->CheckHealth();
    j["health"] = health.ok() ? grpc::health::v1::HealthCheckResponse::ServingStatus_Name(*health)
                              : "UNREACHABLE: " + health.status().message();
    // The queue and the workers, from the runs QUEUED and RUNNING (newest 5000 each).
    for (const auto& [state, key] : {std::pair{drum::v1::RUN_STATE_QUEUED, "queued"},
                                     std::pair{drum::v1::RUN_STATE_RUNNING, "running"}}) {
      drum::v1::ListRunsRequest r;
      r.set_state(state);
      r.set_page_size(1000);
      nlohmann::json runs = nlohmann::json::array();
      int64_t count = 0;
      for (int page = 0; page < 5; ++page) {
        StatusOr<drum::v1::ListRunsResponse> list = s->client->ListRuns(r);
        if (!list.ok()) return SendError(res, list.status());
        count += list->runs_size();
        for (const drum::v1::Run& run : list->runs()) {
          if (runs.size() < 200) runs.push_back(nlohmann::json::parse(ProtoJson(run)));
        }
        if (list->next_page_token().empty()) break;
        r.set_page_token(list->next_page_token());
      }
      j[std::string(key) + "_count"] = count;
      j[key] = runs;
    }
    bool slurm = false;
    for (const auto& r : j["running"]) slurm |= !r.value("slurm_job_id", "").empty();
    for (const auto& r : j["queued"]) slurm |= !r.value("slurm_job_id", "").empty();
    j["executor"] = slurm ? "slurm" : "local";
    j["monitor"] = {{"streams_opened", hub_->streams_opened()}};
    SendJson(res, j.dump());
  });
}

}  // namespace

bool IsLoopbackListen(const std::string& listen) {
  std::string host;
  int port = 0;
  return SplitListen(listen, &host, &port) && IsLoopbackHost(host);
}

Status CheckMonitorOptions(MonitorOptions* o) {
  std::string host;
  int port = 0;
  if (!SplitListen(o->listen, &host, &port)) {
    return Status::InvalidArgument("--listen " + o->listen +
                                   ": expected HOST:PORT (e.g. 127.0.0.1:8080, [::1]:8080)");
  }
  if (o->tls_cert.empty() != o->tls_key.empty()) {
    return Status::InvalidArgument("--tls-cert and --tls-key go together");
  }
  for (const std::string* f : {&o->tls_cert, &o->tls_key}) {
    if (!f->empty() && access(f->c_str(), R_OK) != 0) {
      return Status::InvalidArgument(std::string(f == &o->tls_cert ? "--tls-cert " : "--tls-key ") +
                                     *f + ": cannot read the file");
    }
  }
  if (!IsLoopbackHost(host)) {
    o->sign_in = true;
    if (o->tls_cert.empty() && !o->insecure) {
      return Status::InvalidArgument(
          "--listen " + o->listen +
          ": not a loopback address (127.0.0.0/8, ::1, localhost); anyone on the network "
          "could reach the page: serving beyond this host needs TLS (--tls-cert, --tls-key), "
          "or --insecure to accept that risk (each browser signs in with its own token either "
          "way)");
    }
  }
  return Status::Ok();
}

Status RunMonitor(const MonitorOptions& options) {
  std::string host;
  int port = 0;
  SplitListen(options.listen, &host, &port);
  std::unique_ptr<httplib::Server> svr;
  if (!options.tls_cert.empty()) {
    auto tls =
        std::make_unique<httplib::SSLServer>(options.tls_cert.c_str(), options.tls_key.c_str());
    if (!tls->is_valid()) {
      return Status::InvalidArgument("--tls-cert/--tls-key: not a usable PEM certificate and key");
    }
    svr = std::move(tls);
  } else {
    svr = std::make_unique<httplib::Server>();
  }
  // Every open event stream holds a thread: room for many tabs.
  svr->new_task_queue = [] { return new httplib::ThreadPool(256); };
  svr->set_keep_alive_timeout(30);
  Monitor monitor(options);
  monitor.Install(*svr);
  const int bound =
      port == 0 ? svr->bind_to_any_port(host) : (svr->bind_to_port(host, port) ? port : -1);
  if (bound <= 0) {
    return Status::Unavailable("--listen " + options.listen + ": cannot listen there (in use?)");
  }
  if (!options.port_file.empty()) {
    std::ofstream(options.port_file + ".tmp") << bound << "\n";
    std::filesystem::rename(options.port_file + ".tmp", options.port_file);
  }
  const std::string shown_host = host.find(':') != std::string::npos ? "[" + host + "]" : host;
  std::fprintf(stderr, "drumsim monitor: serving %s://%s:%d/ for drumsimd at %s%s\n",
               options.tls_cert.empty() ? "http" : "https", shown_host.c_str(), bound,
               options.client.server.c_str(),
               options.sign_in ? " (each browser signs in with its token)" : "");
  svr->listen_after_bind();
  return Status::Unavailable("the monitor's listener stopped");
}

}  // namespace drum::client
