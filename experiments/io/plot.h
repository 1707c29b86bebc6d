// Figures, drawn by gnuplot (Debian's gnuplot-nox, installed by scripts/install-deps.sh) from data
// files the commands write anyway. A figure that cannot be drawn is reported, never fatal: the
// numbers are the result, the picture is a view of them.
#pragma once

#include <filesystem>
#include <string>

namespace quadtune {

// Runs `gnuplot` on `script` in directory `dir` (the script's relative paths are relative to
// it). Returns "" on success, else what went wrong (gnuplot missing, its error output).
std::string run_gnuplot(const std::filesystem::path& dir, const std::string& script);

// The common terminal line: PNG, `width` x `height` pixels.
std::string png_terminal(const std::string& output, int width = 900, int height = 600);

}  // namespace quadtune
