// Figures, drawn by gnuplot (Debian's gnuplot-nox, installed by scripts/install-deps.sh) from data
// files the commands write anyway. A figure that cannot be drawn is reported, never fatal: the
// numbers are the result, the picture is a view of them.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace quadtune {

// Runs `gnuplot` on `script` in directory `dir` (the script's relative paths are relative to
// it). Returns "" on success, else what went wrong (gnuplot missing, its error output).
std::string run_gnuplot(const std::filesystem::path& dir, const std::string& script);

// Runs several figure scripts in one gnuplot process, each after `reset session` (the figures are
// drawn as by one run_gnuplot each, without a process start per figure: about 50 ms a start, where
// a small figure takes 40 ms). Returns one entry per script, "" when drawn. When the process
// fails, the scripts run one by one, so each error names its own figure and the others are drawn.
std::vector<std::string> run_gnuplot_batch(const std::filesystem::path& dir,
                                           const std::vector<std::string>& scripts);

// The common terminal line: PNG, `width` x `height` pixels.
std::string png_terminal(const std::string& output, int width = 900, int height = 600);

}  // namespace quadtune
