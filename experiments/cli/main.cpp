// quadtune command-line entry point. Options are parsed with CLI11; every failure becomes a
// message and an exit code (experiments/cli/common.h), never an exception through main.
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/version.h"

int main(int argc, char** argv) {
  namespace cli = quadtune::cli;
  CLI::App app{
      "quadtune: simulate, tune, verify and identify quadrotor flight controllers (backstepping + PID / "
      "fuzzy PID / FEL)"};
  app.set_version_flag("--version",
                       std::string("quadtune ") + quadtune::kVersion + " (" + quadtune::kGitCommit + ")");
  app.require_subcommand(1);
  const std::string line = cli::command_line(argc, argv);
  const std::vector<std::pair<std::string, cli::Runner>> commands = {
      {"simulate", cli::add_simulate(app, line)},
      {"validate", cli::add_validate(app)},
      {"keys", cli::add_keys(app)},
      {"tune", cli::add_tune(app, line)},
      {"verify", cli::add_verify(app, line)},
      {"identify", cli::add_identify(app, line)},
      {"reproduce", cli::add_reproduce(app, line)},
  };
  // The first word names the command: one that is not a command is named in the message (CLI11
  // would only say that a subcommand is required).
  if (argc > 1 && argv[1][0] != '-') {
    const std::string first = argv[1];
    bool known = false;
    std::string names;
    for (const auto& [name, run] : commands) {
      known = known || name == first;
      names += (names.empty() ? "" : ", ") + name;
    }
    if (!known) {
      std::fprintf(stderr, "quadtune: found %s, expected a command: %s (quadtune --help)\n",
                   cli::shown_argument(first).c_str(), names.c_str());
      return cli::kExitBadInput;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : cli::kExitBadInput;
  }
  cli::install_stop_handlers();
  try {
    for (const auto& [name, run] : commands)
      if (app.got_subcommand(name)) return run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "quadtune: internal error: %s\n", e.what());
    return cli::kExitIoError;
  }
  return cli::kExitBadInput;
}
