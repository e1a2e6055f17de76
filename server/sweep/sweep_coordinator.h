// SweepCoordinator: keeps each sweep's fits and state up to date as its point runs
// change state. The worker pool (and CancelRun, for queued points) tells it which
// sweep changed (NotifyRunChanged, a non-blocking enqueue); its own thread then
// re-reads that sweep from the store and, in this order:
//
//   0. with refine "onset" (an unfinished sweep only), adds the refinement's next
//      speeds (RefinementPoints: a pure function of the finished results, one
//      per (forcing, seed) chain whose points are all terminal) as queued point
//      runs, each at the index its chain and step give (SweepSpec), so a repeat
//      adds nothing; a sweep with a CANCELLED point is not refined further and
//      its open points are cancelled (a CancelSweep that raced an addition);
//   1. for every forcing whose points are all terminal, computes the Omega_c fit
//      (server/sweep/sweep_fits.h) and upserts it (kind "omega_c", the forcing's key) if
//      it differs from the stored one;
//      and the onset fit (kind "onset", the forcing's key; the strict regimes at
//      the band's thresholds re-analysed from each run's samples, kept in memory
//      per run since a finished run's samples do not change);
//   2. once at least three forcings have a transition, computes the model fit and
//      upserts it (kind "model") if it differs (so a new transition refits it);
//   3. moves the sweep QUEUED -> RUNNING once a point has started, and to its
//      terminal state once every point is terminal: SUCCEEDED if any point
//      SUCCEEDED, else FAILED if any FAILED ("every point failed"), else CANCELLED.
//
// Fits are written before the state, so a reader that sees the sweep terminal sees
// all its fits. Every step is idempotent, so re-checking a sweep is always safe: the
// daemon re-checks every unfinished sweep at start-up (fits for forcings that
// finished while it was down), and the coordinator re-checks them every
// recheck_seconds as a safety net (e.g. after a store error). At start-up it also
// refits every finished sweep (steps 1-2 only; its state stays), so stored fits follow
// the daemon's analysis code: a fit is rewritten only if the new code answers
// differently, and its update_time says when.
//
// No gRPC reaction and no worker ever waits for it. Thread-safety: all public
// methods are safe from any thread.
#ifndef DRUM_SERVER_SWEEP_SWEEP_COORDINATOR_H_
#define DRUM_SERVER_SWEEP_SWEEP_COORDINATOR_H_

#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "base/mutex.h"
#include "base/status.h"
#include "storage/run_store.h"

namespace drum::server {

class SweepCoordinator {
 public:
  struct Options {
    double recheck_seconds = 10;  // wall s between re-checks of all unfinished sweeps
  };

  // `store` must outlive the coordinator. `on_updated(sweep_id)` (may be empty) is
  // called on the coordinator's thread after a sweep's fits or state changed (the
  // daemon pokes the sweep watchers with it); it must not block.
  SweepCoordinator(storage::RunStore* store, Options options,
                   std::function<void(const std::string&)> on_updated);
  // Stops the thread (if started).
  ~SweepCoordinator();
  SweepCoordinator(const SweepCoordinator&) = delete;
  SweepCoordinator& operator=(const SweepCoordinator&) = delete;

  // Starts the thread; it first re-checks every unfinished sweep. Call once.
  void Start();
  // Stops the thread after the update in progress, if any. Idempotent.
  void Stop();

  // A run of `sweep_id` changed state: schedule an update. Never blocks (a mutex
  // and a queue); "" is ignored.
  void NotifyRunChanged(const std::string& sweep_id);

  // Brings one sweep up to date now, on the calling thread (the thread's work;
  // also used by tests). Sets *changed (may be null) when it wrote a fit or the state.
  // A finished sweep is left alone unless refit_finished: then its fits are
  // recomputed (and rewritten where they differ), its state is not touched.
  Status Update(const std::string& sweep_id, bool* changed = nullptr, bool refit_finished = false);
  // Update(id, _, /*refit_finished=*/true) for every sweep in the store (start-up).
  Status RefitAll();
  // Update() for every unfinished sweep; returns the first error.
  Status UpdateAllUnfinished();

 private:
  void Loop();
  // Update() each sweep in turn, poking on_updated_ for those that changed; returns
  // the first error.
  Status UpdateEach(const std::vector<storage::SweepRecord>& sweeps, bool refit_finished);

  // Update()'s phases, in the order the class comment gives, over one SweepUpdate.
  struct SweepUpdate;
  Status UpdateSweep(const std::string& sweep_id, bool refit_finished, SweepUpdate* u);
  // The spec, the runs and their point results; DATA_LOSS if a grid run is missing.
  Status ReadPoints(SweepUpdate* u);
  // Step 0: the refinement's next speeds (or, once a point is cancelled, the open
  // points cancelled).
  Status Refine(SweepUpdate* u);
  // Step 1 for forcing f (all its points terminal): the Omega_c fit and the onset
  // fit stored where they differ; returns the Omega_c fit.
  StatusOr<nlohmann::json> FitForcing(SweepUpdate* u, size_t f);
  // The strict regimes at the onset band's thresholds of forcing f's succeeded
  // runs, from band_cache_ or re-analysed from their samples.
  void FillStrictRegimeBands(SweepUpdate* u, size_t f);
  // Step 2: the model fit stored where it differs, or removed once it lacks its data.
  Status FitModel(SweepUpdate* u, const std::vector<nlohmann::json>& omega_c_fits);
  // Step 3: QUEUED -> RUNNING once a point started; the terminal state once all are.
  Status AdvanceState(SweepUpdate* u);
  // Upserts the fit (kind, forcing_key) unless the stored one has this text;
  // returns whether it wrote.
  StatusOr<bool> StoreFitIfChanged(SweepUpdate* u, const std::string& kind,
                                   const std::string& forcing_key, const std::string& text);

  storage::RunStore* const store_;
  const Options options_;
  const std::function<void(const std::string&)> on_updated_;

  Mutex mu_;
  std::condition_variable cv_;
  std::deque<std::string> queue_ ABSL_GUARDED_BY(mu_);
  std::set<std::string> queued_ ABSL_GUARDED_BY(mu_);  // the ids in queue_, once each
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;

  // Run id -> its strict regimes at kOnsetBandThresholdsMgd (finished runs only).
  Mutex band_mu_;
  std::map<std::string, std::vector<std::string>> band_cache_ ABSL_GUARDED_BY(band_mu_);
};

}  // namespace drum::server

#endif  // DRUM_SERVER_SWEEP_SWEEP_COORDINATOR_H_
