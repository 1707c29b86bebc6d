// Benchmarks for sim/fel.h. Inputs are a recorded closed loop (FEL + PID on the double-integrator
// attitude plant, 0.01 rad measurement noise). The benchmark replays them into a controller with
// the same initial weights, restarting from those weights at the end of each 2000-step record, so
// it reproduces the closed loop exactly and measures the controller alone (an open-loop replay
// without restarts would let the weights drift without bound).
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "sim/fel.h"

namespace quadtune {
namespace {

constexpr double kH = 0.01;  // control period (s)

FelOptions BenchOptions(bool fast) {
  FelOptions o;
  o.hidden = 100;
  o.output_scale = 0.1;
  o.learning_rate = {0.1, 0.1, 0.1};
  o.init_output_range = 0.0;
  o.fast_tanh = fast;
  return o;
}

AttitudePidGains BenchGains() {
  AttitudePidGains g;
  for (auto& a : g) a = {0.2, 0.05, 0.03};
  return g;
}

Rng InitRng() { return Rng::for_stream(1, "fel_init"); }

struct Record {
  std::vector<AttitudeInput> inputs;
  std::vector<double> u_fb_phi;  // the PID command of the phi axis, the learning signal
};

// 2000 steps (20 s) of the closed loop with I alpha'' = tau per axis.
Record RecordLoop() {
  const double inertia[3] = {2.237568e-3, 2.985236e-3, 4.80374e-3};  // kg m^2
  Rng init = InitRng(), noise = Rng::for_stream(1, "noise");
  FelAttitude c(BenchOptions(true), BenchGains(), kH, init);
  double alpha[3] = {0, 0, 0}, omega[3] = {0, 0, 0};
  auto ref = [](int k, int ax) { return 0.1 * std::sin(2.0 * std::numbers::pi * k * kH / (2.0 + ax)); };
  Record rec;
  for (int k = 0; k < 2000; ++k) {
    AttitudeInput in;
    in.t = k * kH;
    for (int ax = 0; ax < 3; ++ax) {
      in.ref[ax] = ref(k, ax);
      in.ref_ahead1[ax] = ref(k + 1, ax);
      in.ref_ahead2[ax] = ref(k + 2, ax);
      in.meas[ax] = alpha[ax] + 0.01 * noise.normal();
    }
    const AttitudeOutput out = c.update(in);
    rec.inputs.push_back(in);
    rec.u_fb_phi.push_back(out.u_fb[0]);
    for (int ax = 0; ax < 3; ++ax) {
      const double acc = (out.u_fb[ax] + out.u_nn[ax]) / inertia[ax];
      alpha[ax] += kH * omega[ax] + 0.5 * kH * kH * acc;
      omega[ax] += kH * acc;
    }
  }
  return rec;
}

// ns per FelAttitude::update (3 axes, H = 100): arg 1 = fast_tanh, 0 = std::tanh.
void BM_FelAttitudeUpdate(benchmark::State& state) {
  const Record rec = RecordLoop();
  Rng init = InitRng();
  const FelAttitude start(BenchOptions(state.range(0) != 0), BenchGains(), kH, init);
  FelAttitude c = start;
  std::size_t k = 0;
  for (auto _ : state) {
    AttitudeOutput out = c.update(rec.inputs[k]);
    benchmark::DoNotOptimize(out);
    if (++k == rec.inputs.size()) {
      k = 0;
      c = start;  // ~1 us per 2000 updates
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FelAttitudeUpdate)->Arg(1)->Arg(0);

// ns per FelNetwork::step (one axis, H = 100): arg 1 = fast_tanh, 0 = std::tanh.
void BM_FelNetworkStep(benchmark::State& state) {
  const Record rec = RecordLoop();
  const FelOptions o = BenchOptions(state.range(0) != 0);
  Rng init = InitRng();  // the phi network of the recorded controller
  const FelNetwork start(o.hidden, o.output_scale, o.init_range, o.init_output_range, init, o.fast_tanh);
  FelNetwork net = start;
  std::size_t k = 0;
  for (auto _ : state) {
    const AttitudeInput& in = rec.inputs[k];
    double u = net.step({in.ref[0], in.ref_ahead1[0], in.ref_ahead2[0]}, rec.u_fb_phi[k], o.learning_rate[0]);
    benchmark::DoNotOptimize(u);
    if (++k == rec.inputs.size()) {
      k = 0;
      net = start;
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FelNetworkStep)->Arg(1)->Arg(0);

std::vector<double> TanhArgs() {
  Rng rng(4);
  std::vector<double> x(100);
  for (double& v : x) v = rng.uniform(-3.0, 3.0);  // the hidden units' working range
  return x;
}

// 100 tanh evaluations per iteration; items/s counts single evaluations. This is the inline
// fast_tanh compiled for the build's baseline ISA (SSE2 on plain x86-64); the network's own
// tanh loop additionally has an AVX2 clone.
void BM_FastTanh(benchmark::State& state) {
  const std::vector<double> x = TanhArgs();
  std::vector<double> y(x.size());
  for (auto _ : state) {
    for (std::size_t i = 0; i < x.size(); ++i) y[i] = fast_tanh(x[i]);
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(x.size()));
}
BENCHMARK(BM_FastTanh);

void BM_StdTanh(benchmark::State& state) {
  const std::vector<double> x = TanhArgs();
  std::vector<double> y(x.size());
  for (auto _ : state) {
    for (std::size_t i = 0; i < x.size(); ++i) y[i] = std::tanh(x[i]);
    benchmark::DoNotOptimize(y.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(x.size()));
}
BENCHMARK(BM_StdTanh);

}  // namespace
}  // namespace quadtune
