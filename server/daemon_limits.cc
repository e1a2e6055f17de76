#include "server/daemon_limits.h"

#include <cctype>

#include "engine/scene.h"

namespace drum::server {

namespace {

// One limit: its config key / flag, where it lives, its allowed minimum and maximum.
struct LimitKey {
  const char* key;  // config key; the flag is "--" + key with '-' for '_'
  const char* help;
  int64_t min, max;
  int64_t DaemonLimits::*plain = nullptr;       // max_request_bytes
  int64_t engine::CostLimits::*cost = nullptr;  // the int64 cost limits
  bool is_depth = false;                        // CostLimits::max_json_depth (int)
};

const std::vector<LimitKey>& LimitKeys() {
  static const std::vector<LimitKey> keys = {
      {"max_particle_steps", "particles x steps of one run, settling included (default 1e13)", 1,
       INT64_MAX, nullptr, &engine::CostLimits::max_particle_steps},
      {"max_samples", "samples of one run (default 1000000)", 1, INT64_MAX, nullptr,
       &engine::CostLimits::max_samples},
      {"max_snapshots", "ParaView snapshots of one run (default 10000)", 0, INT64_MAX, nullptr,
       &engine::CostLimits::max_snapshots},
      {"max_grid_bytes", "bytes of one run's neighbour grid (default 268435456 = 256 MiB)", 1,
       INT64_MAX, nullptr, &engine::CostLimits::max_grid_bytes},
      {"max_explicit_particles", "particles.explicit entries of one scene (default 1000000)", 1,
       INT64_MAX, nullptr, &engine::CostLimits::max_explicit_particles},
      {"max_json_depth", "nesting depth of scene_json (default 64)", 4, 1000, nullptr, nullptr,
       true},
      {"max_request_bytes", "bytes of one request message (default 16777216 = 16 MiB)", 1024,
       INT32_MAX, &DaemonLimits::max_request_bytes},
  };
  return keys;
}

int64_t Get(const LimitKey& k, const DaemonLimits& l) {
  if (k.plain) return l.*k.plain;
  if (k.cost) return l.cost.*k.cost;
  return l.cost.max_json_depth;
}

void Set(const LimitKey& k, int64_t v, DaemonLimits* l) {
  if (k.plain)
    l->*k.plain = v;
  else if (k.cost)
    l->cost.*k.cost = v;
  else
    l->cost.max_json_depth = static_cast<int>(v);
}

std::string FlagOf(const LimitKey& k) {
  std::string f = std::string("--") + k.key;
  for (char& c : f) {
    if (c == '_') c = '-';
  }
  return f;
}

// An integral value given as an integer or as a number such as 1e13; false when
// it is not integral or does not fit an int64.
bool ToInt64(double v, int64_t* out) {
  if (!(v >= -9.2e18 && v <= 9.2e18) || v != static_cast<double>(static_cast<int64_t>(v)))
    return false;
  *out = static_cast<int64_t>(v);
  return true;
}

}  // namespace

void LimitFlags::Add(CLI::App* app) {
  for (const LimitKey& k : LimitKeys()) {
    // Parsed as a double so that 1e13 is accepted; it must be integral.
    options_.push_back(app->add_option_function<double>(
        FlagOf(k),
        [this, &k](const double& v) {
          int64_t n = 0;
          if (!ToInt64(v, &n)) {
            throw CLI::ValidationError(FlagOf(k),
                                       "expected an integer, got " + engine::FormatNumber(v));
          }
          Set(k, n, &flags_);
        },
        k.help));
  }
}

void LimitFlags::ApplyGiven(DaemonLimits* limits) const {
  const auto& keys = LimitKeys();
  for (size_t i = 0; i < keys.size(); ++i) {
    if (options_[i]->count() > 0) Set(keys[i], Get(keys[i], flags_), limits);
  }
}

bool ApplyLimitConfigKey(const std::string& key, const nlohmann::json& v, DaemonLimits* limits,
                         Status* status) {
  for (const LimitKey& k : LimitKeys()) {
    if (key != k.key) continue;
    int64_t n = 0;
    const bool ok = v.is_number_integer() && !v.is_number_unsigned() ? (n = v.get<int64_t>(), true)
                    : v.is_number()                                  ? ToInt64(v.get<double>(), &n)
                                                                     : false;
    if (!ok) {
      *status = Status::InvalidArgument("config key \"" + key + "\": expected an integer, got " +
                                        engine::EchoJson(v));
    } else {
      Set(k, n, limits);
      *status = Status::Ok();
    }
    return true;
  }
  return false;
}

void AddLimitsToJson(const DaemonLimits& limits, nlohmann::json* config) {
  for (const LimitKey& k : LimitKeys()) (*config)[k.key] = Get(k, limits);
}

Status ValidateLimits(const DaemonLimits& limits) {
  for (const LimitKey& k : LimitKeys()) {
    const int64_t v = Get(k, limits);
    if (v < k.min || v > k.max) {
      return Status::InvalidArgument(std::string(k.key) + " (" + FlagOf(k) + "): value " +
                                     std::to_string(v) + " is out of range; allowed [" +
                                     std::to_string(k.min) + ", " + std::to_string(k.max) + "]");
    }
  }
  return Status::Ok();
}

Status ValidateListenAndWorkers(const std::string& listen, int workers) {
  if (workers < 0 || workers > kMaxWorkers) {
    return Status::InvalidArgument("workers (--workers): value " + std::to_string(workers) +
                                   " is out of range; allowed [0, " + std::to_string(kMaxWorkers) +
                                   "] (0 = one per core)");
  }
  if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0) return Status::Ok();
  const size_t colon = listen.rfind(':');
  const std::string port = colon == std::string::npos ? "" : listen.substr(colon + 1);
  bool digits = !port.empty() && port.size() <= 10;
  for (char c : port) digits = digits && std::isdigit(static_cast<unsigned char>(c));
  if (!digits || std::stoll(port) > 65535) {
    return Status::InvalidArgument("listen (--listen): \"" + engine::EchoText(listen) +
                                   "\": the port must be a number in [0, 65535] (0 picks a free "
                                   "one); expected HOST:PORT or unix:PATH");
  }
  return Status::Ok();
}

}  // namespace drum::server
