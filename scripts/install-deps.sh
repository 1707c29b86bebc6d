#!/usr/bin/env bash
# Installs, with apt-get, whatever of quadtune's build and test dependencies is missing.
# Idempotent: with everything present it changes nothing and does not touch the network.
# With --fuzz: only what scripts/fuzz.sh needs besides them (clang's libFuzzer).
set -euo pipefail

packages=(
  cmake g++ make git
  ninja-build            # the build tool scripts/build.sh uses (make works too, slower)
  libeigen3-dev          # Eigen3::Eigen
  libxsimd-dev           # xsimd (flights in SIMD lanes: sim/plant_lanes.h)
  libtomlplusplus-dev    # tomlplusplus::tomlplusplus (experiment files)
  libcli11-dev           # CLI11::CLI11 (command line)
  nlohmann-json3-dev     # nlohmann_json::nlohmann_json (manifests)
  libfccp-dev            # fast-cpp-csv-parser (waypoint CSV files)
  libssl-dev             # OpenSSL::Crypto (SHA-256 of the resolved configuration)
  libgtest-dev           # GTest::gtest_main
  libbenchmark-dev       # benchmark::benchmark
  libnlopt-cxx-dev       # NLopt::nlopt (tune: global and local searches)
  libceres-dev           # Ceres::ceres (tune: least squares; identify: model fitting)
  libboost-dev           # Boost::headers (verify: Boost.Math distributions and quantiles)
  libopenmpi-dev openmpi-bin  # MPI::MPI_CXX, mpirun (verify across ranks)
  gnuplot-nox            # convergence.png, residuals.png and the verify figures
  clang                  # the sanitizer pass's compiler (scripts/test.sh) and the fuzz build's
  libomp-14-dev          # OpenMP for clang (the simulator's batch runs)
  pybind11-dev python3-dev  # the Python module (import quadtune; experiments/python/)
  python3-numpy python3-pytest python3-matplotlib  # its arrays, its tests, docs/examples/sweep.py
)

fuzz_packages=(
  libfuzzer-14-dev       # libFuzzer of Debian's clang 14 (-fsanitize=fuzzer; scripts/fuzz.sh)
)
if [ "${1:-}" = "--fuzz" ]; then packages=("${fuzz_packages[@]}"); fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "installing: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
