#include "sim/simulator.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <deque>
#include <map>
#include <optional>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <omp.h>

#include "sim/control_period.h"
#include "sim/keys.h"
#include "sim/plant_lanes.h"
#include "sim/rng.h"

namespace quadtune {

std::string_view to_string(ControllerKind k) {
  switch (k) {
    case ControllerKind::kPid: return "pid";
    case ControllerKind::kFuzzyPid: return "fuzzy_pid";
    case ControllerKind::kFel: return "fel";
  }
  return "?";
}

std::optional<ControllerKind> controller_kind_from_string(std::string_view s) {
  if (s == "pid") return ControllerKind::kPid;
  if (s == "fuzzy_pid") return ControllerKind::kFuzzyPid;
  if (s == "fel") return ControllerKind::kFel;
  return std::nullopt;
}

std::string_view to_string(RunStatus s) { return s == RunStatus::kOk ? "ok" : "diverged"; }

long Scenario::steps() const { return std::lround(duration_s / control_period_s); }  // IsValid bounds it

bool Scenario::IsValid(std::string* error) const {
  // Each key against its declared range (sim/keys.cpp), then what relates keys to each other.
  if (!keys_are_valid(*this, error)) return false;
  const double n_steps = duration_s / control_period_s;
  if (!(n_steps >= 0.5 && n_steps <= kMaxSteps))
    return fail(error, "experiment.duration / experiment.control_period must give between 1 and " +
                           number_text(kMaxSteps) + " control steps, found " + number_text(duration_s) +
                           " s / " + number_text(control_period_s) + " s = " + number_text(n_steps));
  if (!trajectory) return fail(error, "trajectory is missing");
  for (const auto& d : disturbances) {
    if (!std::isfinite(d.amplitude) || !std::isfinite(d.omega1) || !std::isfinite(d.omega2) ||
        !std::isfinite(d.phase))
      return fail(error, "disturbance amplitude, omega1, omega2 and phase must be finite");
    if (std::isnan(d.t_start) || std::isnan(d.t_end) || !(d.t_start < d.t_end))
      return fail(error, "disturbance window needs t_start < t_end, found " + number_text(d.t_start) +
                             " .. " + number_text(d.t_end));
  }
  if (!(limits.thrust_max_N > limits.thrust_min_N))
    return fail(error, "limits.thrust_max: expected > limits.thrust_min (" +
                           number_text(limits.thrust_min_N) + " N), found " +
                           number_text(limits.thrust_max_N) + " N");
  // The components' own checks (their relations, e.g. fuzzy kp_max > kp_min). Every controller's
  // options are checked whichever is selected: --controller may switch later.
  std::string sub;
  if (!position_gains.IsValid(&sub)) return fail(error, "position_controller." + sub);
  if (!validate(controller.pid, &sub)) return fail(error, "attitude.pid." + sub);
  if (!controller.fuzzy.IsValid(&sub)) return fail(error, "attitude." + sub);
  if (!controller.fel.IsValid(&sub)) return fail(error, "attitude." + sub);
  return true;
}

namespace {

// The samples of a batch's flights that are functions of t_j = j h alone, computed once per
// batch and shared read-only: the reference (with FEL's feed-forward attitude) per trajectory, and
// the disturbances per set of acting terms. The flights of a campaign or a tuning evaluation
// mostly fly one trajectory under one set of disturbances. An entry is the very value the flight
// would compute, so the bits do not change. Built before the parallel region; the flights are
// grouped through ordered maps on their keys' bits, so a batch of n distinct keys (a drawn inertia
// changes the acting terms of every run) costs n log n, not n^2.
class SharedSamples {
 public:
  // What one flight reads (null: it computes its own, as a flight alone on its key does).
  struct Of {
    const std::vector<period::RefSample>* reference = nullptr;
    const std::vector<DisturbanceValue>* disturbance = nullptr;
  };

  explicit SharedSamples(std::span<const Scenario> scenarios) : of_(scenarios.size()) {
    std::map<std::vector<std::uint64_t>, Group> refs, dists;
    std::vector<std::vector<DisturbanceTerm>> terms(scenarios.size());
    for (std::size_t i = 0; i < scenarios.size(); ++i) {
      const Scenario& s = scenarios[i];
      const double h = s.control_period_s;
      // t_0 .. t_{N+2}: the ring's last look-ahead.
      join(refs[{reinterpret_cast<std::uintptr_t>(s.trajectory.get()), bits(h), bits(s.plant.g), lookahead(s)}], i,
           s.steps() + 3);
      if (!s.disturbances_enabled || s.disturbances.empty()) continue;
      terms[i] = acting_disturbances(s.disturbances, s.plant, s.disturbance_angular_unit);
      std::vector<std::uint64_t> key = {bits(h)};
      for (const DisturbanceTerm& d : terms[i])  // the fields evaluate_disturbances reads
        key.insert(key.end(), {static_cast<std::uint64_t>(d.channel), static_cast<std::uint64_t>(d.shape),
                               bits(d.amplitude), bits(d.omega1), bits(d.omega2), bits(d.phase), bits(d.t_start),
                               bits(d.t_end)});
      join(dists[std::move(key)], i, s.steps());
    }
    for (const auto& [key, g] : refs) {
      if (g.users.size() < 2) continue;  // one flight computes its own, at the same cost
      const Scenario& s = scenarios[g.users.front()];
      std::vector<period::RefSample>& table = refs_.emplace_back();
      for (long j = 0; j < g.length; ++j)
        table.push_back(period::sample(*s.trajectory, static_cast<double>(j) * s.control_period_s, s.plant.g, lookahead(s)));
      for (const std::size_t i : g.users) of_[i].reference = &table;
    }
    for (const auto& [key, g] : dists) {
      if (g.users.size() < 2) continue;
      const double h = scenarios[g.users.front()].control_period_s;
      std::vector<DisturbanceValue>& table = dists_.emplace_back();
      for (long j = 0; j < g.length; ++j)
        table.push_back(evaluate_disturbances(terms[g.users.front()], static_cast<double>(j) * h + 0.5 * h));
      for (const std::size_t i : g.users) of_[i].disturbance = &table;
    }
  }
  const Of& of(std::size_t i) const { return of_[i]; }

  // Whether a flight of `s` computes FEL's feed-forward attitude with its reference.
  static bool lookahead(const Scenario& s) { return s.controller.kind == ControllerKind::kFel; }

 private:
  // The flights on one key and the samples the longest of them needs.
  struct Group {
    std::vector<std::size_t> users;
    long length = 0;
  };
  static void join(Group& g, std::size_t i, long length) {
    g.users.push_back(i);
    g.length = std::max(g.length, length);
  }
  static std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

  std::deque<std::vector<period::RefSample>> refs_;  // a deque: the flights hold pointers into it
  std::deque<std::vector<DisturbanceValue>> dists_;
  std::vector<Of> of_;
};

// One flight of the loop, period by period: control() does steps 1-5 up to the plant and hands
// over the period's coefficients; the caller advances state() over the period (integrate_lanes,
// W flights at a time); advance() does step 6. simulate() and fly_lanes() drive it.
class Flight {
 public:
  // `sc` must be valid (Scenario::IsValid) and outlive the flight, as must `shared`: its reference
  // and disturbance samples on the control grid when the batch computed them (SharedSamples).
  Flight(const Scenario& sc, StepSink* sink, const SharedSamples::Of& shared = {})
      : sc_(sc),
        sink_(sink),
        shared_(shared),
        h_(sc.control_period_s),
        traj_(*sc.trajectory),
        ctrl_(period::make_controller(sc)),
        rng_(sc.seed),
        actuators_(sc.actuators, h_),
        req_(traj_.step_time()),
        state_(sc.initial_state),
        // References at t_k, t_{k+1}, t_{k+2} (eq. 29 looks two control steps ahead).
        lookahead_(SharedSamples::lookahead(sc)),
        ring_{reference(0), reference(1), reference(2)},
        dist_(sc.disturbances_enabled
                  ? acting_disturbances(sc.disturbances, sc.plant, sc.disturbance_angular_unit)
                  : std::vector<DisturbanceTerm>{}) {
    const std::vector<std::string> extra_names = ctrl_->extra_column_names();
    extra_.resize(extra_names.size());
    if (sink_) sink_->begin(extra_names);
    // Numerical faults end the run as diverged, with the reason and the time, like any divergence:
    // a start that cannot be flown, a non-finite reference, eq. (22)/(27)-(28) or the command
    // overflowing.
    fault_ = period::unflyable(state_, " at t=0 s (the initial state)");
    n_fly_ = fault_.empty() ? sc.steps() : 0;
  }

  // Whether another period is to be flown.
  bool flying() const { return !ended_ && k_ < n_fly_; }
  int substeps() const { return sc_.integration_substeps; }

  // Steps 1-5 of period k up to the plant. True when the plant is to move over [t_k, t_k + h),
  // with `c` its coefficients and state() the state to advance; false when the period ends the run.
  bool control(PeriodCoefficientsT<double>& c) {
    PositionLane p;
    if (!begin_control(nullptr, p)) return false;
    position_lanes(1, std::span<PositionLane>(&p, 1));
    return end_control(p, c);
  }

  // control() in stages, for lanes. The period's noise draws (noise_lanes) when the flight has noise;
  // step 1 and the position stage's inputs (false when the period ends the run), with the draws of
  // `noise` (nullptr: drawn here); then, once position_lanes() has computed `p`, steps 2-5.
  bool noisy() const { return sc_.noise.enabled; }
  NoiseLane noise_lane() { return {&rng_.pose, {}}; }
  bool begin_control(const NoiseLane* noise, PositionLane& p) {
    const period::RefSample& now = ring_[0];
    if (!period::finite(now.ref)) {
      const double t = static_cast<double>(k_) * h_;
      fault_ = "non-finite reference at t=" + number_text(t) + " s";
      res_.t_end = t;
      ended_ = true;
      return false;
    }
    NoiseLane own;
    if (noisy() && !noise) {
      own = noise_lane();
      noise_lanes(1, std::span<NoiseLane>(&own, 1));
      noise = &own;
    }
    static constexpr double kQuiet[kNoisePerPeriod] = {};
    meas_ = period::measure(state_, sc_.noise, noise ? noise->z : kQuiet, rng_.velocity, rng_.rate);  // 1.
    period::position_inputs(sc_, now.ref, meas_, state_, p);
    return true;
  }
  bool end_control(const PositionLane& p, PeriodCoefficientsT<double>& c) {
    const double t = static_cast<double>(k_) * h_;
    const period::RefSample& now = ring_[0];
    const period::PeriodValues v = period::control_period(sc_, t, ring_, meas_, p, *ctrl_, actuators_, disturbance(k_),
                                          res_.saturation);  // 2.-3.

    // 4. log row k and accumulate the metrics (e = reference - true state).
    const std::array<double, kNumChannels> e = {now.ref.pos.x() - state_[kX], now.ref.pos.y() - state_[kY],
                                                now.ref.pos.z() - state_[kZ], v.phi_ref - state_[kPhi],
                                                v.theta_ref - state_[kTheta], now.ref.psi - state_[kPsi]};
    const std::array<double, kNumChannels> effort = {
        0.0, 0.0, v.u.thrust_N, v.u.torque_Nm[0], v.u.torque_Nm[1], v.u.torque_Nm[2]};
    acc_.add(t, e, effort);
    req_.add(period::requirement_sample(t, e, now.ref, v, state_, p.cos_tilt));
    if (sink_) period::record_period(*sink_, t, state_, now, v, *ctrl_, row_, extra_);
    res_.rows = k_ + 1;

    // 5. the plant moves over [t_k, t_k + h), unless the command itself is already lost.
    std::string reason = period::lost_command(v, t);
    if (!reason.empty()) {
      res_.t_end = t;
      end(std::move(reason));
      return false;
    }
    c = PeriodCoefficientsT<double>(to_scalar_params(sc_.plant), v.u, to_scalar_forcing(v.forcing));
    return true;
  }

  StateVector& state() { return state_; }
  double period_s() const { return h_; }

  // Step 6, once state() has been advanced over period k: the divergence check at t_{k+1}.
  void advance() {
    ring_[0] = ring_[1];
    ring_[1] = ring_[2];
    ring_[2] = reference(k_ + 3);
    res_.t_end = static_cast<double>(k_ + 1) * h_;
    std::string reason = period::divergence_reason(state_, ring_[0].ref, sc_.divergence, res_.t_end);
    if (!reason.empty()) end(std::move(reason));
    ++k_;
  }

  // The result, once flying() is false.
  RunResult finish() {
    RunResult res = std::move(res_);
    if (!fault_.empty()) {
      res.status = RunStatus::kDiverged;
      res.reason = std::move(fault_);
    }
    res.metrics = acc_.finish(h_);
    res.requirements = req_.finish();
    // Policy: a diverged run has no metrics (its partial sums would reward flying less).
    if (res.status == RunStatus::kDiverged) {
      res.metrics = Metrics::undefined(res.metrics.rows);
      res.requirements = res.requirements.undefined();
    }
    res.final_state = state_;
    if (auto* fel = dynamic_cast<const FelAttitude*>(ctrl_.get())) res.fel_final_weights = fel->weights();
    return res;
  }

 private:
  // The reference at t_j = j h: the batch's table, or computed (the same function of j either way).
  period::RefSample reference(long j) const {
    if (shared_.reference && j < static_cast<long>(shared_.reference->size()))
      return (*shared_.reference)[static_cast<std::size_t>(j)];
    return period::sample(traj_, static_cast<double>(j) * h_, sc_.plant.g, lookahead_);
  }
  // The disturbances over period j, sampled at its middle, t_j + h/2: a window (a, b) of eq.
  // (43)-(47) whose ends lie on the control grid then acts over exactly [a, b).
  DisturbanceValue disturbance(long j) const {
    if (shared_.disturbance && j < static_cast<long>(shared_.disturbance->size()))
      return (*shared_.disturbance)[static_cast<std::size_t>(j)];
    return evaluate_disturbances(dist_, static_cast<double>(j) * h_ + 0.5 * h_);
  }

  void end(std::string reason) {
    res_.status = RunStatus::kDiverged;
    res_.reason = std::move(reason);
    ended_ = true;
  }

  const Scenario& sc_;
  StepSink* sink_;
  SharedSamples::Of shared_;
  double h_;
  const Trajectory& traj_;
  // Per-run state: the controller, the random streams, the actuators, the metric sums.
  std::unique_ptr<AttitudeController> ctrl_;
  period::NoiseStreams rng_;
  period::Actuators actuators_;
  MetricsAccumulator acc_;
  RequirementAccumulator req_;
  StateVector state_;
  bool lookahead_;
  period::RefSample ring_[3];
  period::Measurement meas_;  // step 1's, between begin_control() and end_control()
  std::vector<DisturbanceTerm> dist_;
  std::vector<double> extra_;
  StepRecord row_;
  RunResult res_;
  std::string fault_;
  long n_fly_ = 0;
  long k_ = 0;
  bool ended_ = false;
};

// The narrowest width of at most `width` that holds n flights in one group (`width` for more): a
// batch's last flights, or a rank's share of 12 in 8 lanes, then move in 4 lanes, not in 8 half
// empty (a wider batch costs more per operation). The bits do not depend on it.
int fit_width(int width, std::size_t n) {
  for (const int w : {1, 2, 4, 8})
    if (w <= width && static_cast<std::size_t>(w) >= n && lanes_supported(w)) return w;
  return width;
}

// Flies scenarios[i] into out[i] for every i taken from `next`, `width` flights in lockstep: each
// period, every lane's controller runs (scalar), then the lanes' plants move together
// (integrate_lanes). A lane whose flight ends takes the next scenario at once, so the lanes stay
// full until the queue is empty. Flights never interact, so out[i] does not depend on the lane, the
// batch-mates, the width or the order in which threads take scenarios.
void fly_lanes(std::span<const Scenario> scenarios, const SharedSamples& shared, std::span<RunResult> out,
               int width, std::atomic<long>& next, std::atomic<long>* flights_done) {
  const long n = static_cast<long>(scenarios.size());
  std::vector<std::optional<Flight>> lane(static_cast<std::size_t>(width));
  std::vector<long> index(static_cast<std::size_t>(width), -1);
  std::vector<PeriodCoefficientsT<double>> coeff(static_cast<std::size_t>(width));
  std::vector<LanePeriod> periods;
  std::vector<PositionLane> position(static_cast<std::size_t>(width));
  std::vector<NoiseLane> noise(static_cast<std::size_t>(width));
  std::vector<const NoiseLane*> noise_of(static_cast<std::size_t>(width));
  std::vector<std::size_t> staged, moving, group, rest;  // lanes staged for the position stage; moving
  periods.reserve(static_cast<std::size_t>(width));
  const auto done = [&](std::size_t l) {
    out[static_cast<std::size_t>(index[l])] = lane[l]->finish();
    lane[l].reset();
    if (flights_done) flights_done->fetch_add(1, std::memory_order_relaxed);
  };
  // Puts the next scenario that has a period to fly into lane l; leaves it empty at the queue's end.
  const auto refill = [&](std::size_t l) {
    for (long i = next.fetch_add(1, std::memory_order_relaxed); i < n;
         i = next.fetch_add(1, std::memory_order_relaxed)) {
      index[l] = i;
      lane[l].emplace(scenarios[static_cast<std::size_t>(i)], nullptr, shared.of(static_cast<std::size_t>(i)));
      if (lane[l]->flying()) return;
      done(l);
    }
  };
  for (std::size_t l = 0; l < lane.size(); ++l) refill(l);
  // A lane whose flight ends takes the next scenario, which controls its period alone (width 1:
  // the same bits) when the batch's position stage has already run.
  const auto control_alone = [&](std::size_t l) {
    while (lane[l] && !lane[l]->control(coeff[l])) {
      done(l);
      refill(l);
    }
    if (lane[l]) moving.push_back(l);
  };
  for (;;) {
    moving.clear();
    staged.clear();
    // The noise of every flight that has it, in lanes; then step 1 and the position stage.
    std::size_t noisy = 0;
    for (std::size_t l = 0; l < lane.size(); ++l) {
      noise_of[l] = nullptr;
      if (!lane[l] || !lane[l]->noisy()) continue;
      noise[noisy] = lane[l]->noise_lane();  // `noise` holds `width` entries: no reallocation
      noise_of[l] = &noise[noisy++];
    }
    noise_lanes(fit_width(width, noisy), std::span<NoiseLane>(noise.data(), noisy));
    for (std::size_t l = 0; l < lane.size(); ++l) {
      // A flight refilled here draws its own noise (begin_control with nullptr).
      for (const NoiseLane* z = noise_of[l]; lane[l] && !lane[l]->begin_control(z, position[staged.size()]); z = nullptr) {
        done(l);
        refill(l);
      }
      if (lane[l]) staged.push_back(l);
    }
    position_lanes(fit_width(width, staged.size()), std::span<PositionLane>(position.data(), staged.size()));
    for (std::size_t i = 0; i < staged.size(); ++i) {
      const std::size_t l = staged[i];
      if (lane[l]->end_control(position[i], coeff[l])) {
        moving.push_back(l);
        continue;
      }
      done(l);
      refill(l);
      control_alone(l);
    }
    if (moving.empty()) return;
    // The lanes move together when their substeps agree (the usual case); otherwise a group per count.
    while (!moving.empty()) {
      const int substeps = lane[moving.front()]->substeps();
      group.clear();
      rest.clear();
      for (const std::size_t l : moving) (lane[l]->substeps() == substeps ? group : rest).push_back(l);
      periods.clear();
      for (const std::size_t l : group) periods.push_back({&coeff[l], lane[l]->period_s(), lane[l]->state().data()});
      integrate_lanes(fit_width(width, periods.size()), substeps, periods);
      for (const std::size_t l : group) {
        lane[l]->advance();
        if (!lane[l]->flying()) {
          done(l);
          refill(l);
        }
      }
      moving.swap(rest);
    }
  }
}

// BatchOptions::lanes: 0 = the machine's widest.
int lane_width(int lanes) {
  if (lanes == 0) return machine_lanes();
  require_lanes(lanes);
  return lanes;
}

}  // namespace

RunResult simulate(const Scenario& sc, StepSink* sink) {
  std::string err;
  if (!sc.IsValid(&err)) throw std::invalid_argument(err);
  // One flight: lanes of width 1, the same loop as a batch.
  Flight flight(sc, sink);
  PeriodCoefficientsT<double> c;
  while (flight.flying() && flight.control(c)) {
    const LanePeriod period{&c, flight.period_s(), flight.state().data()};
    integrate_lanes(1, flight.substeps(), std::span<const LanePeriod>(&period, 1));
    flight.advance();
  }
  return flight.finish();
}

std::vector<RunResult> simulate_batch(std::span<const Scenario> scenarios, int threads, const BatchOptions& options) {
  // Validate first: an exception must not escape an OpenMP region.
  const int width = lane_width(options.lanes);
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    std::string err;
    if (!scenarios[i].IsValid(&err))
      throw std::invalid_argument("scenario " + std::to_string(i) + ": " + err);
  }
  std::vector<RunResult> out(scenarios.size());
  const SharedSamples shared(scenarios);
  std::atomic<long> next{0};
  // Each thread keeps `width` lanes full from the shared queue; each flight writes only its own
  // slot, so the output does not depend on the schedule.
#pragma omp parallel num_threads(threads > 0 ? threads : omp_get_max_threads())
  fly_lanes(scenarios, shared, out, width, next, options.flights_done);
  return out;
}

}  // namespace quadtune
