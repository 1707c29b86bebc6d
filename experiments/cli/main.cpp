// quadtune's entry point. The command line lives in the cli library (experiments/cli/app.cpp), where
// it is compiled once with the commands rather than parsing CLI11 a second time for this file.
#include "experiments/cli/commands.h"

int main(int argc, char** argv) { return quadtune::cli::run_quadtune(argc, argv); }
