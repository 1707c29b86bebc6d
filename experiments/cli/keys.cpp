// `quadtune keys`: the key registry and the named tuning spaces, as the README shows them.
#include <cstdio>
#include <memory>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/cli/key_docs.h"

namespace quadtune::cli {

Runner add_keys(CLI::App& app) {
  auto spaces = std::make_shared<bool>(false);
  auto* k = app.add_subcommand(
      "keys",
      "List every experiment-file key (type, unit, default, allowed values, search range) as Markdown");
  k->add_flag("--spaces", *spaces, "List the named tuning spaces instead");
  return [spaces] {
    std::fputs((*spaces ? spaces_markdown() : keys_markdown()).c_str(), stdout);
    return kExitOk;
  };
}

}  // namespace quadtune::cli
