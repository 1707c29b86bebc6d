#include "experiments/study/reproduce.h"

#include <algorithm>
#include <chrono>

#include "experiments/study/study_internal.h"
#include "sim/rng.h"

// The study's steps in order (experiments/study/reproduce.h), the checks made before any flight
// and the plan behind the progress display; each step lives in the study_*.cpp file named in
// experiments/study/study_internal.h.
namespace quadtune {
namespace study_detail {

ReproduceOutcome Study::run() {
  ReproduceOutcome out;
  // Load and check everything first: a bad file fails before any flight.
  const Experiment position_ex = load_inputs();
  check_held_out();
  plan();

  // 1. Tuning.
  auto t = std::chrono::steady_clock::now();
  tune_all(position_ex.name);
  stamp("tuning", t);

  // 2. Verification, the complete override files, the figures.
  t = std::chrono::steady_clock::now();
  verify_all();
  stamp("verification", t);
  t = std::chrono::steady_clock::now();
  if (root()) {  // the figures and tables are files only: rank 0's
    for (const auto& cr : main_) figure_flights(cr);
    draw_figures();
  }
  stamp("figures", t);

  // 3. Tables 1 and 2.
  t = std::chrono::steady_clock::now();
  if (root()) {
    tables(out);
    table3();
  }
  stamp("tables", t);

  // 4. Conditions.
  t = std::chrono::steady_clock::now();
  run_conditions();
  stamp("conditions", t);

  // 5. README, manifest.
  check_stop();
  if (!root()) return out;
  folder_->write("README.md", readme());
  seconds_["total"] = since_start();
  out.figure_errors = figure_errors_;
  out.wall_seconds = since_start();
  folder_->commit(manifest());
  return out;
}

// The experiment files, each loaded and checked once; two trajectories may not share a name.
// Returns the position experiment (where k1..k6 are tuned).
Experiment Study::load_inputs() {
  for (const auto& f : c_.study.experiments) {
    shipped_.push_back(load_checked_experiment(f));
    traj_.push_back(shipped_.back().name);
  }
  for (std::size_t i = 0; i < traj_.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (traj_[i] == traj_[j])
        throw ConfigError(c_.file.string() + ": study.experiments: two files are named \"" + traj_[i] + "\"");
  return load_checked_experiment(c_.study.position_experiment);
}

// No campaign run seed may be a training or validation seed (held-out means disjoint).
void Study::check_held_out() const {
  const long runs = std::max(
      {c_.verify.runs, c_.conditions.runs, c_.conditions.model_error_runs, c_.conditions.prior_runs});
  auto in = [](std::uint64_t s, std::int64_t first, long count) {
    return s >= static_cast<std::uint64_t>(first) && s < static_cast<std::uint64_t>(first + count);
  };
  for (long r = 0; r < runs; ++r) {
    const std::uint64_t s = derive_seed(c_.verify.seed, static_cast<std::uint64_t>(r));
    if (in(s, c_.tune.train_seed_first, c_.tune.train_seed_count) ||
        in(s, c_.tune.validation_seed_first, c_.tune.validation_seed_count))
      throw ConfigError(
          c_.file.string() + ": verify.seed: campaign run " + std::to_string(r) + " flies seed " +
          std::to_string(s) +
          ", a training or validation seed; expected held-out seeds (choose another verify.seed)");
  }
}

// The model-error conditions' part of the plan (study_model_error.cpp): adds their work units to
// total_ and returns their steps.
long Study::plan_model_error() {
  const StudyConditionSettings& c = c_.conditions;
  const long T = static_cast<long>(traj_.size());
  const long fel = flight_units(ControllerKind::kFel), pid = flight_units(ControllerKind::kPid);
  // Two arms per level: the PID once, FEL twice.
  const long simple =
      static_cast<long>(c.actuator_lags.size() + c.inertia_factors.size() + c.disturbance_units.size());
  total_ += simple * T * c.model_error_runs * (pid + 2 * fel);
  long prior_flights = 0;
  for (double k : c.prior_flight_counts) prior_flights += 1 + static_cast<long>(k);
  total_ += 2 * T * c.prior_runs *
            (static_cast<long>(c.prior_flight_counts.size()) * pid + 2 * prior_flights * fel);
  const long cells = static_cast<long>(c.derivative_sources.size() * c.derivative_noise_levels.size());
  const long per_eval = c.derivative_train_seed_count * static_cast<long>(c_.tune.mass_factors.size());
  total_ += cells * T *
            (c.model_error_runs * (pid + 2 * fel) + c.derivative_retune_budget * per_eval * (pid + fel));
  const long levels = simple + 2 * static_cast<long>(c.prior_flight_counts.size()) + cells;
  return 2 * levels * T + 2 * cells * T;
}

// The plan, in work units, for the ETA, and the number of steps the progress line counts.
void Study::plan() {
  const std::vector<ControllerKind>& all = kAllKinds;
  const std::vector<ControllerKind>& pf = kPidFel;
  const long T = static_cast<long>(traj_.size());
  total_ = tune_units(c_.tune.position_budget, ControllerKind::kPid);
  for (auto k : all) total_ += T * tune_units(c_.tune.budget, k);
  total_ += T * campaign_units(c_.verify.runs, all) + T * 3 * 60;
  const long levels = static_cast<long>(c_.conditions.noise_levels.size() + c_.conditions.gain_scales.size() +
                                        c_.conditions.shipped_gain_scales.size() +
                                        c_.conditions.learning_rate_multipliers.size() +
                                        c_.conditions.retune_noise_levels.size());
  total_ += levels * T * campaign_units(c_.conditions.runs, pf);
  const Scenario& s0 = shipped_.front().scenario;
  long retuned = 0;
  for (double l : c_.conditions.retune_noise_levels)
    if (!is_base_noise(l, s0)) {
      total_ += T * (tune_units(c_.conditions.retune_budget, ControllerKind::kPid) +
                     tune_units(c_.conditions.retune_budget, ControllerKind::kFel));
      ++retuned;
    }
  const long model_error = plan_model_error();
  // Steps: the tuning stages, one campaign per trajectory and level, the figures, the conditions' outputs.
  stages_ = static_cast<int>(1 + 3 * T + (c_.tune.fuzzy_near_pid ? T : 0) + 2 * T * retuned + T + levels * T +
                             model_error + 2);
}

}  // namespace study_detail

ReproduceOutcome run_reproduce(const ReproduceOptions& options) {
  study_detail::StudyRanks ranks(options.comm);
  ReproduceOutcome interrupted;
  interrupted.interrupted = true;
  if (!ranks.root()) {
    ReproduceOptions mine = options;  // rank 0 decides when to stop and shows the progress
    mine.stop = nullptr;
    mine.progress = nullptr;
    study_detail::Study study(mine, nullptr, ranks);
    try {
      ReproduceOutcome o = study.run();
      ranks.end_wait();
      return o;
    } catch (const study_detail::Stop&) {
      return interrupted;
    } catch (const StudyRanksEnded&) {
      throw;
    } catch (const std::exception& e) {
      ranks.drain(e.what(), dynamic_cast<const ConfigError*>(&e) || dynamic_cast<const std::invalid_argument*>(&e));
      throw;
    } catch (...) {
      ranks.drain("unknown error", false);
      throw;
    }
  }
  try {
    OutputFolder folder(options.out);
    study_detail::Study study(options, &folder, ranks);
    ReproduceOutcome o = study.run();
    ranks.end('d');
    return o;
  } catch (const study_detail::Stop&) {
    ranks.end('s');
    return interrupted;
  } catch (...) {
    ranks.end('a');
    throw;
  }
}

}  // namespace quadtune
