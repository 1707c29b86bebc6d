// The headers most test files include and none of them changes: precompiled once per build for
// every test executable (tests/CMakeLists.txt, QUADTUNE_PCH). Only third-party and standard
// headers: a change to a quadtune header must not rebuild it.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <nlohmann/json.hpp>
