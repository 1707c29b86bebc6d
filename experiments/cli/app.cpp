// The quadtune command line: the subcommands parsed with CLI11; every failure becomes a message and
// an exit code (experiments/cli/common.h), never an exception out of run_quadtune.
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/toml_section.h"
#include "experiments/version.h"

namespace quadtune::cli {

int run_quadtune(int argc, char** argv) {
  CLI::App app{
      "quadtune: simulate, tune, verify and identify quadrotor flight controllers (backstepping + PID / "
      "fuzzy PID / FEL)"};
  app.set_version_flag("--version",
                       std::string("quadtune ") + quadtune::kVersion + " (" + quadtune::kGitCommit + ")");
  app.require_subcommand(1);
  const std::string line = command_line(argc, argv);
  const std::vector<std::pair<std::string, Runner>> commands = {
      {"simulate", add_simulate(app, line)},
      {"validate", add_validate(app)},
      {"keys", add_keys(app)},
      {"tune", add_tune(app, line)},
      {"verify", add_verify(app, line)},
      {"identify", add_identify(app, line)},
      {"reproduce", add_reproduce(app, line)},
  };
  // The first word names the command: one that is not a command is named in the message (CLI11
  // would only say that a subcommand is required).
  if (argc > 1 && argv[1][0] != '-') {
    const std::string first = argv[1];
    bool known = false;
    std::vector<std::string> names;
    for (const auto& [name, run] : commands) {
      known = known || name == first;
      names.push_back(name);
    }
    if (!known) {
      std::fprintf(stderr, "quadtune: found %s, expected a command: %s (quadtune --help)\n",
                   shown_argument(first).c_str(), toml_section::names_with_suggestion(first, names).c_str());
      return kExitBadInput;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : kExitBadInput;
  }
  install_stop_handlers();
  try {
    for (const auto& [name, run] : commands)
      if (app.got_subcommand(name)) return run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "quadtune: internal error: %s\n", e.what());
    return kExitIoError;
  }
  return kExitBadInput;
}

}  // namespace quadtune::cli
