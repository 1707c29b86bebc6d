// manifest.json of the study: the command's provenance and the reproduce part (configuration,
// experiments, every seed, budgets, run counts, condition levels, stages, campaigns, wall times).
#include <omp.h>

#include "experiments/io/provenance.h"
#include "experiments/study/study_internal.h"
#include "sim/rng.h"

namespace quadtune::study_detail {

nlohmann::json Study::manifest() const {
  nlohmann::json m = command_provenance(o_.command_line);
  std::vector<std::int64_t> train, val;
  for (long i = 0; i < c_.tune.train_seed_count; ++i) train.push_back(c_.tune.train_seed_first + i);
  for (long i = 0; i < c_.tune.validation_seed_count; ++i) val.push_back(c_.tune.validation_seed_first + i);
  std::vector<std::uint64_t> run_seeds;
  for (long r = 0; r < std::max({c_.verify.runs, c_.conditions.runs, c_.conditions.model_error_runs,
                                 c_.conditions.prior_runs});
       ++r)
    run_seeds.push_back(derive_seed(c_.verify.seed, static_cast<std::uint64_t>(r)));
  nlohmann::json ex = nlohmann::json::array();
  for (const auto& e : shipped_)
    ex.push_back(
        {{"file", e.path.string()}, {"name", e.name}, {"config_sha256_as_shipped", e.config_sha256}});
  m["reproduce"] = {
      {"config", c_.file.string()},
      {"config_sha256", c_.sha256},
      {"quick", c_.quick},
      {"threads", o_.threads > 0 ? o_.threads : omp_get_max_threads()},
      {"experiments", ex},
      {"position_experiment", c_.study.position_experiment.string()},
      {"seeds",
       {{"training", train},
        {"validation", val},
        {"training_mass_factors", c_.tune.mass_factors},
        {"search_seed", c_.tune.seed},
        {"campaign_seed", c_.verify.seed},
        {"run_seed_rule", "run i flies derive_seed(campaign_seed, i) (sim/rng.h)"},
        {"run_seeds", run_seeds},
        {"bootstrap_seed", c_.study.bootstrap_seed}}},
      {"budgets",
       {{"algorithm", c_.tune.algorithm},
        {"local_algorithm", c_.tune.local_algorithm},
        {"position", c_.tune.position_budget},
        {"attitude", c_.tune.budget},
        {"retune", c_.conditions.retune_budget}}},
      {"verify", {{"runs", c_.verify.runs}, {"mass", c_.verify.mass.describe()}}},
      {"conditions",
       {{"runs", c_.conditions.runs},
        {"noise_levels", c_.conditions.noise_levels},
        {"gain_scales", c_.conditions.gain_scales},
        {"shipped_gain_scales", c_.conditions.shipped_gain_scales},
        {"not_flown", skipped_},
        {"gain_stop_failure_rate", c_.conditions.gain_stop_failure_rate},
        {"learning_rate_multipliers", c_.conditions.learning_rate_multipliers},
        {"retune_noise_levels", c_.conditions.retune_noise_levels},
        {"model_error",
         {{"runs", c_.conditions.model_error_runs},
          {"actuator_lags", c_.conditions.actuator_lags},
          {"actuator_delay_steps", c_.conditions.actuator_delay_steps},
          {"inertia_factors", c_.conditions.inertia_factors},
          {"disturbance_units", c_.conditions.disturbance_units},
          {"prior_flight_counts", c_.conditions.prior_flight_counts},
          {"prior_runs", c_.conditions.prior_runs},
          {"prior_plant",
           {{"actuator_lag", c_.conditions.prior_actuator_lag},
            {"inertia_factor", c_.conditions.prior_inertia_factor}}},
          {"derivative_sources", c_.conditions.derivative_sources},
          {"derivative_noise_levels", c_.conditions.derivative_noise_levels},
          {"derivative_retune",
           {{"budget", c_.conditions.derivative_retune_budget},
            {"train_seed_count", c_.conditions.derivative_train_seed_count},
            {"validation_seed_count", c_.conditions.derivative_validation_seed_count}}},
          {"learning_arm",
           {{"rule",
             "fixed hyperparameters shown to learn by tests/test_fel.cpp (LearnsOverRepeatedFlights...)"},
            {"hidden", c_.conditions.learning_hidden},
            {"learning_rate", c_.conditions.learning_rate},
            {"output_scale", c_.conditions.learning_output_scale},
            {"init_range", c_.conditions.learning_init_range},
            {"init_output_range", c_.conditions.learning_init_output_range}}}}}}},
      {"table_interval",
       "percentile, joint paired bootstrap stratified by trajectory (experiments/study/reproduce.h)"},
      {"confidence", c_.study.confidence},
      {"bootstrap_resamples", c_.study.bootstrap_resamples},
      {"stages", stage_log_},
      {"campaigns", campaign_log_},
      {"flights", {{"flown", flown_}, {"reused", reused_}}},
      {"figure_errors", figure_errors_},
  };
  m["wall_seconds"] = seconds_;
  m["threads"] = o_.threads > 0 ? o_.threads : omp_get_max_threads();  // per rank
  m["mpi_ranks"] = ranks_.size();
  m["status"] = "ok";
  return m;
}

}  // namespace quadtune::study_detail
