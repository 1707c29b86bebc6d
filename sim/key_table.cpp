// The registry's table: every experiment key with its type, unit, range, documentation and the
// Scenario field it stands for (sim/keys.h serves it; sim/key_table.h declares the builders).
#include "sim/key_table.h"

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace quadtune::key_table {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

KeyRange any() { return {}; }
KeyRange positive() { return {0.0, kInf, false, false}; }
KeyRange non_negative() { return {0.0, kInf, true, false}; }
KeyRange closed(double lo, double hi) { return {lo, hi, true, true}; }
KeyRange open_closed(double lo, double hi) { return {lo, hi, false, true}; }
KeyRange open(double lo, double hi) { return {lo, hi, false, false}; }

constexpr const char* kAxes[3] = {"phi", "theta", "psi"};

// Builders: one line per key below. `ref` returns the field the key stands for.
class Registry {
 public:
  std::vector<KeySpec> keys;

  KeySpec& number(std::string name, std::string unit, KeyRange range, std::string doc,
                  std::function<double&(Scenario&)> ref) {
    KeySpec k = base(std::move(name), KeyType::kNumber, std::move(unit), std::move(doc));
    k.range = range;
    k.numbers = [ref](Scenario& s) { return &ref(s); };
    return add(std::move(k));
  }
  KeySpec& number_or_inf(std::string name, std::string unit, KeyRange range, std::string doc,
                         std::function<double&(Scenario&)> ref) {
    KeySpec& k = number(std::move(name), std::move(unit), range, std::move(doc), std::move(ref));
    k.type = KeyType::kNumberOrInf;
    return k;
  }
  KeySpec& vector3(std::string name, std::string unit, KeyRange range, std::string doc,
                   std::function<double*(Scenario&)> first, KeyType type = KeyType::kVector3) {
    KeySpec k = base(std::move(name), type, std::move(unit), std::move(doc));
    k.range = range;
    k.numbers = std::move(first);
    return add(std::move(k));
  }
  template <class Int>
  KeySpec& integer(std::string name, std::string unit, std::int64_t lo, std::int64_t hi, std::string doc,
                   std::function<Int&(Scenario&)> ref) {
    KeySpec k = base(std::move(name), KeyType::kInteger, std::move(unit), std::move(doc));
    k.int_lo = lo;
    k.int_hi = hi;
    k.range = closed(static_cast<double>(lo), static_cast<double>(hi));
    k.get_int = [ref](const Scenario& s) { return static_cast<std::int64_t>(ref(const_cast<Scenario&>(s))); };
    k.set_int = [ref](Scenario& s, std::int64_t v) { ref(s) = static_cast<Int>(v); };
    return add(std::move(k));
  }
  KeySpec& boolean(std::string name, std::string doc, std::function<bool&(Scenario&)> ref) {
    KeySpec k = base(std::move(name), KeyType::kBoolean, "", std::move(doc));
    k.flag = [ref](Scenario& s) { return &ref(s); };
    return add(std::move(k));
  }
  KeySpec& text(std::string name, std::vector<std::string> choices, std::string doc,
                std::function<std::string(const Scenario&)> get,
                std::function<void(Scenario&, const std::string&)> set) {
    KeySpec k = base(std::move(name), KeyType::kString, "", std::move(doc));
    k.choices = std::move(choices);
    k.get_text = std::move(get);
    k.set_text = std::move(set);
    return add(std::move(k));
  }
  KeySpec& table_array(std::string name, std::string doc, std::string default_text) {
    KeySpec k = base(std::move(name), KeyType::kTableArray, "", std::move(doc));
    k.default_text = std::move(default_text);
    return add(std::move(k));
  }

 private:
  static KeySpec base(std::string name, KeyType type, std::string unit, std::string doc) {
    KeySpec k;
    k.name = std::move(name);
    k.type = type;
    k.unit = std::move(unit);
    k.doc = std::move(doc);
    return k;
  }
  KeySpec& add(KeySpec k) {
    keys.push_back(std::move(k));
    return keys.back();
  }
};

KeySpec& tune(KeySpec& k, double lo, double hi, bool log) {
  k.tune = TuneRange{lo, hi, log};
  return k;
}
KeySpec& fixed(KeySpec& k, std::string why) {
  k.not_tunable = std::move(why);
  return k;
}

std::string timing_name(LegTiming t) { return t == LegTiming::kQuintic ? "quintic" : "linear"; }
LegTiming timing_from(const std::string& s) {
  return s == "quintic" ? LegTiming::kQuintic : LegTiming::kLinear;
}

constexpr const char* kTypeNames[] = {"conical", "square", "spiral", "hover", "step", "waypoints"};

}  // namespace

std::vector<KeySpec> build_keys() {
  Registry r;
  const std::string mission = "it defines the mission, not the controller";

  // [experiment]
  r.text(
       "experiment.name", {}, "names the default output folders; letters, digits, '-', '_', '.'",
       [](const Scenario& s) { return s.name; }, [](Scenario& s, const std::string& v) { s.name = v; })
      .default_text = "the file's stem";
  r.text(
      "experiment.description", {}, "free text", [](const Scenario& s) { return s.description; },
      [](Scenario& s, const std::string& v) { s.description = v; });
  fixed(r.number("experiment.duration", "s", positive(),
                 "flight length; N = round(duration / control_period) steps",
                 [](Scenario& s) -> double& { return s.duration_s; }),
        mission);
  fixed(r.number("experiment.control_period", "s", positive(), "h: control and logging period",
                 [](Scenario& s) -> double& { return s.control_period_s; }),
        "a numerical setting");
  fixed(r.integer<int>("experiment.integration_substeps", "", 1, 100000, "RK4 steps per control period",
                       [](Scenario& s) -> int& { return s.integration_substeps; }),
        "a numerical setting");
  fixed(r.integer<std::uint64_t>("experiment.seed", "", 0, std::numeric_limits<std::int64_t>::max(),
                                 "run seed: measurement-noise, velocity-noise and FEL-initialisation streams",
                                 [](Scenario& s) -> std::uint64_t& { return s.seed; }),
        "a seed");
  r.text(
      "experiment.controller", controller_names(), "attitude controller",
      [](const Scenario& s) { return std::string(to_string(s.controller.kind)); },
      [](Scenario& s, const std::string& v) { s.controller.kind = *controller_kind_from_string(v); });

  // [plant]
  r.number("plant.mass", "kg", positive(),
           "nominal mass m (the controller's; the true one changes with weight_change)",
           [](Scenario& s) -> double& { return s.plant.mass; });
  r.number("plant.Ix", "kg m^2", positive(), "roll inertia",
           [](Scenario& s) -> double& { return s.plant.Ix; });
  r.number("plant.Iy", "kg m^2", positive(), "pitch inertia",
           [](Scenario& s) -> double& { return s.plant.Iy; });
  r.number("plant.Iz", "kg m^2", positive(), "yaw inertia",
           [](Scenario& s) -> double& { return s.plant.Iz; });
  r.number("plant.true_mass_factor", "", positive(),
           "true mass / nominal mass from t = 0 (model error; verify's mass draw sets it)",
           [](Scenario& s) -> double& { return s.true_mass_factor; });
  r.number("plant.g", "m/s^2", positive(), "gravitational acceleration",
           [](Scenario& s) -> double& { return s.plant.g; });
  // The rotor mixer (sim/mixer.h): read by identify on logs of rotor commands; the simulator
  // applies T and tau (eq. 2-4) and never mixes.
  r.text(
      "plant.rotor_layout", {"x", "+"},
      "rotor layout of the mixer: x (rotors on the diagonals) or + (on the body axes), sim/mixer.h",
      [](const Scenario& s) { return std::string(to_string(s.rotors.layout)); },
      [](Scenario& s, const std::string& v) { s.rotors.layout = *rotor_layout_from_string(v); });
  r.number("plant.arm_length", "m", positive(), "l: centre to rotor axis (mixer; identify --fit)",
           [](Scenario& s) -> double& { return s.rotors.arm_length_m; });
  r.number("plant.thrust_coefficient", "N/(rad/s)^2", positive(),
           "k_T: rotor thrust = k_T omega^2 (mixer; identify --fit)",
           [](Scenario& s) -> double& { return s.rotors.thrust_coefficient; });
  r.number("plant.drag_coefficient", "N m/(rad/s)^2", positive(),
           "k_D: rotor drag torque = k_D omega^2 (mixer; identify --fit)",
           [](Scenario& s) -> double& { return s.rotors.drag_coefficient; });
  r.vector3("plant.command_to_speed", "rad/s", any(),
            "c0, c1, c2 of omega = c0 + c1 c + c2 c^2 for normalised rotor commands c in [0, 1] (mixer)",
            [](Scenario& s) { return s.rotors.command_to_speed.data(); });

  // [trajectory]
  r.text(
      "trajectory.type", {kTypeNames, kTypeNames + 6}, "reference trajectory",
      [](const Scenario& s) { return std::string(kTypeNames[static_cast<int>(s.trajectory_spec.type)]); },
      [](Scenario& s, const std::string& v) {
        s.trajectory_spec.type =
            static_cast<TrajectoryType>(std::find(kTypeNames, kTypeNames + 6, v) - kTypeNames);
      });
  auto tnum = [&](std::string name, std::string unit, KeyRange range, std::string doc,
                  std::function<double&(Scenario&)> ref) {
    fixed(r.number("trajectory." + name, std::move(unit), range, std::move(doc), std::move(ref)), mission);
  };
  tnum("conical.radius_rate", "m/s", any(), "a in x = a t sin(w t) (eq. 48)",
       [](Scenario& s) -> double& { return s.trajectory_spec.conical.radius_rate; });
  tnum("conical.omega", "rad/s", any(), "w (eq. 48-49)",
       [](Scenario& s) -> double& { return s.trajectory_spec.conical.omega; });
  tnum("conical.climb_rate", "m/s", any(), "c in z = c t + z0 (eq. 50)",
       [](Scenario& s) -> double& { return s.trajectory_spec.conical.climb_rate; });
  tnum("conical.z0", "m", any(), "z0 (eq. 50)",
       [](Scenario& s) -> double& { return s.trajectory_spec.conical.z0; });
  tnum("conical.yaw_amplitude", "rad", any(), "A in psi = A sin(w_psi t) (eq. 51)",
       [](Scenario& s) -> double& { return s.trajectory_spec.conical.yaw_amplitude; });
  tnum("conical.yaw_omega", "rad/s", any(), "w_psi (eq. 51)",
       [](Scenario& s) -> double& { return s.trajectory_spec.conical.yaw_omega; });
  tnum("spiral.radius", "m", positive(), "helix radius R",
       [](Scenario& s) -> double& { return s.trajectory_spec.spiral.radius; });
  tnum("spiral.omega", "rad/s", any(), "turn rate",
       [](Scenario& s) -> double& { return s.trajectory_spec.spiral.omega; });
  tnum("spiral.climb_rate", "m/s", any(), "climb rate",
       [](Scenario& s) -> double& { return s.trajectory_spec.spiral.climb_rate; });
  tnum("spiral.z0", "m", any(), "start altitude",
       [](Scenario& s) -> double& { return s.trajectory_spec.spiral.z0; });
  tnum("spiral.yaw_amplitude", "rad", any(), "yaw amplitude",
       [](Scenario& s) -> double& { return s.trajectory_spec.spiral.yaw_amplitude; });
  tnum("spiral.yaw_omega", "rad/s", any(), "yaw rate",
       [](Scenario& s) -> double& { return s.trajectory_spec.spiral.yaw_omega; });
  tnum("square.side", "m", positive(), "side length",
       [](Scenario& s) -> double& { return s.trajectory_spec.square.side; });
  tnum("square.altitude", "m", any(), "altitude",
       [](Scenario& s) -> double& { return s.trajectory_spec.square.altitude; });
  tnum("square.leg_time", "s", positive(), "time per side",
       [](Scenario& s) -> double& { return s.trajectory_spec.square.leg_time; });
  tnum("square.x0", "m", any(), "first vertex x",
       [](Scenario& s) -> double& { return s.trajectory_spec.square.x0; });
  tnum("square.y0", "m", any(), "first vertex y",
       [](Scenario& s) -> double& { return s.trajectory_spec.square.y0; });
  tnum("square.yaw", "rad", any(), "constant yaw",
       [](Scenario& s) -> double& { return s.trajectory_spec.square.yaw; });
  fixed(r.integer<int>("trajectory.square.laps", "", 1, 100000, "laps",
                       [](Scenario& s) -> int& { return s.trajectory_spec.square.laps; }),
        mission);
  r.text(
      "trajectory.square.timing", {"linear", "quintic"},
      "constant speed per leg (paper) or rest-to-rest minimum jerk",
      [](const Scenario& s) { return timing_name(s.trajectory_spec.square.timing); },
      [](Scenario& s, const std::string& v) { s.trajectory_spec.square.timing = timing_from(v); });
  fixed(r.vector3("trajectory.hover.position", "m", any(), "hover point",
                  [](Scenario& s) { return s.trajectory_spec.hover.position.data(); }),
        mission);
  tnum("hover.yaw", "rad", any(), "hover yaw",
       [](Scenario& s) -> double& { return s.trajectory_spec.hover.yaw; });
  fixed(r.vector3("trajectory.step.from", "m", any(), "position before the step",
                  [](Scenario& s) { return s.trajectory_spec.step.from.data(); }),
        mission);
  fixed(r.vector3("trajectory.step.to", "m", any(), "position after the step",
                  [](Scenario& s) { return s.trajectory_spec.step.to.data(); }),
        mission);
  tnum("step.yaw_from", "rad", any(), "yaw before the step",
       [](Scenario& s) -> double& { return s.trajectory_spec.step.yaw_from; });
  tnum("step.yaw_to", "rad", any(), "yaw after the step",
       [](Scenario& s) -> double& { return s.trajectory_spec.step.yaw_to; });
  tnum("step.time", "s", any(), "step time",
       [](Scenario& s) -> double& { return s.trajectory_spec.step.time; });
  r.text(
      "trajectory.waypoints.file", {},
      "CSV with header t,x,y,z,psi (s, m, rad), relative to the file that names it; its contents enter "
      "config_sha256",
      [](const Scenario& s) { return s.trajectory_spec.waypoints.file; },
      [](Scenario& s, const std::string& v) { s.trajectory_spec.waypoints.file = v; });
  r.text(
      "trajectory.waypoints.timing", {"linear", "quintic"}, "as trajectory.square.timing",
      [](const Scenario& s) { return timing_name(s.trajectory_spec.waypoints.timing); },
      [](Scenario& s, const std::string& v) { s.trajectory_spec.waypoints.timing = timing_from(v); });

  // [initial_state]
  r.boolean("initial_state.at_reference", "start at the reference position, velocity and yaw at t = 0",
            [](Scenario& s) -> bool& { return s.initial_at_reference; });
  const std::string start = "the start state is not a controller parameter";
  fixed(r.vector3("initial_state.position", "m", any(), "start position (at_reference = false)",
                  [](Scenario& s) { return s.initial_state.data() + kX; }),
        start)
      .default_text = "reference";
  fixed(r.vector3("initial_state.velocity", "m/s", any(), "start velocity (at_reference = false)",
                  [](Scenario& s) { return s.initial_state.data() + kVx; }),
        start)
      .default_text = "reference / 0";
  fixed(r.vector3("initial_state.attitude", "rad", any(),
                  "start roll, pitch, yaw (yaw: the reference's with at_reference)",
                  [](Scenario& s) { return s.initial_state.data() + kPhi; }),
        start)
      .default_text = "0, 0, reference yaw";
  fixed(r.vector3("initial_state.rates", "rad/s", any(), "start body rates",
                  [](Scenario& s) { return s.initial_state.data() + kP; }),
        start);

  // [disturbances]
  r.boolean("disturbances.enabled", "", [](Scenario& s) -> bool& { return s.disturbances_enabled; });
  r.table_array("disturbances.terms", "array of tables, keys below (disturbances.terms[].*)", "eq. 43-47");
  r.text(
      "disturbances.angular_unit", {"acceleration", "torque"},
      "how angle terms written in rad/s^2 (eq. 45-47; the paper gives no unit) act: \"acceleration\" = the "
      "torque I x value "
      "(assumed reading), \"torque\" = the value itself in N m (logged d_* is then the value); N m terms are "
      "unaffected",
      [](const Scenario& s) {
        return std::string(s.disturbance_angular_unit == AngularDisturbanceUnit::kTorque ? "torque"
                                                                                         : "acceleration");
      },
      [](Scenario& s, const std::string& v) {
        s.disturbance_angular_unit =
            v == "torque" ? AngularDisturbanceUnit::kTorque : AngularDisturbanceUnit::kAcceleration;
      });

  // [noise]
  r.boolean("noise.enabled", "", [](Scenario& s) -> bool& { return s.noise.enabled; });
  r.number("noise.position_std", "m", non_negative(), "Gaussian, per control sample, on x, y, z",
           [](Scenario& s) -> double& { return s.noise.position_std_m; });
  r.number("noise.attitude_std", "rad", non_negative(), "on phi, theta, psi",
           [](Scenario& s) -> double& { return s.noise.attitude_std_rad; });
  r.number("noise.velocity_std", "m/s", non_negative(), "on vx, vy, vz (own stream)",
           [](Scenario& s) -> double& { return s.noise.velocity_std_mps; });
  r.number("noise.rate_std", "rad/s", non_negative(),
           "gyro noise on the body rates p, q, r (own stream \"rate_noise\"; logged p_meas, q_meas, r_meas); "
           "paper silent, assumed 0",
           [](Scenario& s) -> double& { return s.noise.rate_std_radps; });

  // [weight_change]
  r.boolean("weight_change.enabled", "", [](Scenario& s) -> bool& { return s.weight_change.enabled; });
  r.number("weight_change.time", "s", any(), "the true mass becomes factor x nominal from this time on",
           [](Scenario& s) -> double& { return s.weight_change.time_s; });
  r.number("weight_change.factor", "", positive(), "true mass / nominal mass after the change",
           [](Scenario& s) -> double& { return s.weight_change.factor; });

  // [limits]
  r.number("limits.thrust_min", "N", non_negative(), "T >= thrust_min",
           [](Scenario& s) -> double& { return s.limits.thrust_min_N; });
  r.number("limits.thrust_max", "N", positive(), "T <= thrust_max (> thrust_min)",
           [](Scenario& s) -> double& { return s.limits.thrust_max_N; });
  r.vector3("limits.torque_max", "N m", positive(), "|tau| per axis",
            [](Scenario& s) { return s.limits.torque_max_Nm.data(); });
  r.number("limits.tilt_max", "rad", open_closed(0.0, kHalfPi), "on phi_ref, theta_ref",
           [](Scenario& s) -> double& { return s.limits.tilt_max_rad; });

  // [actuators]: not in the paper (assumed model, sim/simulator.h)
  const std::string plant_model = "a model of the vehicle, not of the controller";
  fixed(r.vector3(
            "actuators.time_constant", "s", non_negative(),
            "first-order lag of [T, tau_phi, tau_theta, tau_psi] after saturation, discrete at the control "
            "rate: "
            "u_act[k] = u_act[k-1] + (1 - exp(-h / c)) (sat(u_cmd[k - delay_steps]) - u_act[k-1]); 0 = none; "
            "assumed (paper: none)",
            [](Scenario& s) { return s.actuators.time_constant_s.data(); }, KeyType::kVector4),
        plant_model);
  fixed(r.integer<int>("actuators.delay_steps", "control periods", 0, 100000,
                       "transport delay of the saturated command before the lag; commands before t = 0 equal "
                       "the first; assumed (paper: none)",
                       [](Scenario& s) -> int& { return s.actuators.delay_steps; }),
        plant_model);

  // [divergence]
  r.number("divergence.max_tilt", "rad", open(0.0, kHalfPi),
           "|phi| or |theta| beyond it ends the run (eq. 3 is singular at pi/2)",
           [](Scenario& s) -> double& { return s.divergence.max_tilt_rad; });
  r.number("divergence.max_position_error", "m", positive(), "|p_ref - p| beyond it ends the run",
           [](Scenario& s) -> double& { return s.divergence.max_position_error_m; });
  r.number("divergence.max_yaw_error", "rad", positive(), "|psi_ref - psi| beyond it ends the run",
           [](Scenario& s) -> double& { return s.divergence.max_yaw_error_rad; });
  fixed(r.number_or_inf("divergence.min_altitude", "m", any(),
                        "z below it ends the run as diverged (the ground); \"-inf\" = off (default, keeps "
                        "older results); shipped experiments: 0",
                        [](Scenario& s) -> double& { return s.divergence.min_altitude_m; }),
        "a bound of the flight, not a controller setting");

  // [position_controller]: eq. 22-24
  double PositionGains::*ks[6] = {&PositionGains::k1, &PositionGains::k2, &PositionGains::k3,
                                  &PositionGains::k4, &PositionGains::k5, &PositionGains::k6};
  const char* kdoc[6] = {"x channel (eq. 23)", "x channel (eq. 23)", "y channel (eq. 24)",
                         "y channel (eq. 24)", "z channel (eq. 22)", "z channel (eq. 22)"};
  for (int i = 0; i < 6; ++i) {
    auto m = ks[i];
    tune(r.number("position_controller.k" + std::to_string(i + 1), "1/s", positive(),
                  std::string("backstepping gain, ") + kdoc[i],
                  [m](Scenario& s) -> double& { return s.position_gains.*m; }),
         0.1, 50.0, true);
  }

  // [attitude]: the D term's de/dt for PID, fuzzy PID and FEL's PID alike (sim/pid.h)
  r.text(
      "attitude.derivative", {"difference", "gyro", "filtered"},
      "de/dt of the D term: \"difference\" (eq. 38) (e_k - e_{k-1}) / h; \"gyro\" (r_k - r_{k-1}) / h - w_k, "
      "r the tracked "
      "reference, w the Euler rate from eq. (3) at the measured angles and the gyro's p, q, r; \"filtered\" "
      "D_k = D_{k-1} + "
      "(1 - exp(-2 pi f_c h)) ((e_k - e_{k-1}) / h - D_{k-1}), D_{-1} = 0; all 0 at k = 0 but gyro's -w_0; "
      "the fuzzy PID's de(k) is "
      "h D_k (e_k - e_{k-1} for difference)",
      [](const Scenario& s) {
        const DerivativeSource d = s.controller.derivative.source;
        return std::string(d == DerivativeSource::kGyro       ? "gyro"
                           : d == DerivativeSource::kFiltered ? "filtered"
                                                              : "difference");
      },
      [](Scenario& s, const std::string& v) {
        s.controller.derivative.source = v == "gyro"       ? DerivativeSource::kGyro
                                         : v == "filtered" ? DerivativeSource::kFiltered
                                                           : DerivativeSource::kDifference;
      });
  tune(r.number("attitude.derivative_cutoff_hz", "Hz", positive(),
                "f_c of attitude.derivative = \"filtered\" (first-order low-pass on the difference "
                "quotient); assumed default",
                [](Scenario& s) -> double& { return s.controller.derivative.cutoff_hz; }),
       0.5, 50.0, true);

  // [attitude.pid.<axis>]: eq. 38
  for (int a = 0; a < 3; ++a) {
    const std::string p = std::string("attitude.pid.") + kAxes[a] + ".";
    tune(r.number(p + "kp", "N m/rad", non_negative(), "eq. 38 gain (also FEL's feedback part)",
                  [a](Scenario& s) -> double& { return s.controller.pid[a].kp; }),
         0.005, 0.4, true);
    tune(r.number(p + "ki", "N m/(rad s)", non_negative(), "eq. 38 gain",
                  [a](Scenario& s) -> double& { return s.controller.pid[a].ki; }),
         1e-4, 0.03, true);
    tune(r.number(p + "kd", "N m s/rad", non_negative(), "eq. 38 gain",
                  [a](Scenario& s) -> double& { return s.controller.pid[a].kd; }),
         5e-4, 0.2, true);
  }
  // [attitude.fuzzy_pid.<axis>]: Zhao, Tomizuka, Isaka (1993)
  for (int a = 0; a < 3; ++a) {
    const std::string p = std::string("attitude.fuzzy_pid.") + kAxes[a] + ".";
    tune(r.number(p + "kp_min", "N m/rad", positive(), "Kp at Kp' = 0",
                  [a](Scenario& s) -> double& { return s.controller.fuzzy.axes[a].kp_min; }),
         0.002, 0.2, true);
    tune(r.number(p + "kp_max", "N m/rad", positive(), "Kp at Kp' = 1 (> kp_min)",
                  [a](Scenario& s) -> double& { return s.controller.fuzzy.axes[a].kp_max; }),
         0.004, 0.4, true);
    tune(r.number(p + "kd_min", "N m s/rad", positive(), "Kd at Kd' = 0",
                  [a](Scenario& s) -> double& { return s.controller.fuzzy.axes[a].kd_min; }),
         5e-4, 0.03, true);
    tune(r.number(p + "kd_max", "N m s/rad", positive(), "Kd at Kd' = 1 (> kd_min)",
                  [a](Scenario& s) -> double& { return s.controller.fuzzy.axes[a].kd_max; }),
         1e-3, 0.06, true);
    tune(r.number(p + "e_max", "rad", positive(), "the error universe [-e_max, e_max]",
                  [a](Scenario& s) -> double& { return s.controller.fuzzy.axes[a].e_max; }),
         0.05, 2.0, true);
    tune(r.number(p + "de_max", "rad per control step", positive(), "the de(k) = e(k) - e(k-1) universe",
                  [a](Scenario& s) -> double& { return s.controller.fuzzy.axes[a].de_max; }),
         0.01, 0.5, true);
  }
  // [attitude.fel]: eq. 29-39
  r.integer<int>("attitude.fel.hidden", "", 1, 100000, "hidden units per axis (paper: 100)",
                 [](Scenario& s) -> int& { return s.controller.fel.hidden; });
  tune(r.vector3("attitude.fel.learning_rate", "", closed(0.0, 1.0),
                 "eta per axis (paper: between 0 and 1; 0 freezes the network); with the normalised step "
                 "(eta / |dy/dW|^2, sim/fel.h) "
                 "the fraction of the feedback command u_pid the network absorbs per control step at the "
                 "current input",
                 [](Scenario& s) { return s.controller.fel.learning_rate.data(); }),
       1e-6, 1.0, true);  // 1e-6: 1e-4 /s, off in a flight
  tune(r.number("attitude.fel.output_scale", "", positive(),
                "u_nn = limits.torque_max x output_scale x net2 per axis (not in the paper); dimensionless "
                "since the normalised "
                "step (was N m): sets the initial output, not the adaptation speed",
                [](Scenario& s) -> double& { return s.controller.fel.output_scale; }),
       1e-4, 0.1, true);
  r.number("attitude.fel.init_range", "", non_negative(), "W1, b1 drawn uniform in +-range (paper: 1)",
           [](Scenario& s) -> double& { return s.controller.fel.init_range; });
  tune(r.number("attitude.fel.init_output_range", "", non_negative(),
                "W2, b2 drawn uniform in +-range (paper: 1)",
                [](Scenario& s) -> double& { return s.controller.fel.init_output_range; }),
       1e-3, 1.0, true);
  r.number_or_inf("attitude.fel.learning_signal_bound", "N m", positive(),
                  "clip of u_pid in the learning signal only; \"inf\" = off",
                  [](Scenario& s) -> double& { return s.controller.fel.learning_signal_bound; });
  r.boolean("attitude.fel.fast_tanh", "fast tanh in the loop (error bound in sim/fel.h)",
            [](Scenario& s) -> bool& { return s.controller.fel.fast_tanh; });
  return std::move(r.keys);
}

// disturbances.terms[] entries: the loader reads them into DisturbanceTerm with unit conversion,
// so these declarations carry no accessors (documentation and allowed values only).
std::vector<KeySpec> build_term_keys() {
  auto k = [](std::string name, KeyType type, std::string unit, KeyRange range,
              std::vector<std::string> choices, std::string doc, std::string def) {
    KeySpec s;
    s.name = "disturbances.terms[]." + name;
    s.type = type;
    s.unit = std::move(unit);
    s.range = range;
    s.choices = std::move(choices);
    s.doc = std::move(doc);
    s.default_text = std::move(def);
    return s;
  };
  return {
      k("channel", KeyType::kString, "", {}, {"z", "phi", "theta", "psi"}, "required", "-"),
      k("shape", KeyType::kString, "", {}, {"constant", "sin_cos", "sine"},
        "constant; sin_cos = amplitude sin(omega1 t) cos(omega2 t); sine = amplitude sin(omega1 t + phase)",
        "constant"),
      k("amplitude", KeyType::kNumber, "unit", any(), {}, "in `unit`", "0"),
      k("unit", KeyType::kString, "", {}, {"m/s^2", "g", "N m", "rad/s^2"},
        "m/s^2 or g for z; N m or rad/s^2 for the angles", "m/s^2 / N m"),
      k("omega1", KeyType::kNumber, "rad/s", any(), {}, "", "0"),
      k("omega2", KeyType::kNumber, "rad/s", any(), {}, "", "0"),
      k("phase", KeyType::kNumber, "rad", any(), {}, "", "0"),
      k("t_start", KeyType::kNumberOrInf, "s", any(), {},
        "open window (t_start, t_end); \"-inf\"/\"inf\" allowed", "-inf"),
      k("t_end", KeyType::kNumberOrInf, "s", any(), {}, "", "inf"),
      k("source", KeyType::kString, "", {}, {}, "free text: where the term comes from", ""),
  };
}

}  // namespace quadtune::key_table
