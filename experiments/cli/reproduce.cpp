#include <CLI/CLI.hpp>
#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
namespace quadtune::cli {
Runner add_reproduce(CLI::App&, const std::string&) { return [] { return kExitBadInput; }; }
}
