// The commands of the quadtune binary. Each add_<command> declares the subcommand's options on
// `app` and returns what runs it once the command line is parsed (the process exit code).
#pragma once

#include <functional>
#include <string>

namespace CLI {
class App;
}

namespace quadtune::cli {

using Runner = std::function<int()>;

Runner add_simulate(CLI::App& app, const std::string& command_line);
Runner add_validate(CLI::App& app);
Runner add_keys(CLI::App& app);
Runner add_tune(CLI::App& app, const std::string& command_line);
Runner add_verify(CLI::App& app, const std::string& command_line);
Runner add_identify(CLI::App& app, const std::string& command_line);
Runner add_reproduce(CLI::App& app, const std::string& command_line);

// The whole command line of the quadtune binary (main.cpp): parses argv, runs the command, returns
// the process exit code (experiments/cli/common.h).
int run_quadtune(int argc, char** argv);

}  // namespace quadtune::cli
