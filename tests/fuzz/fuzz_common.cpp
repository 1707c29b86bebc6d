#include <cstdlib>
#include <fstream>

#include <sys/stat.h>
#include <unistd.h>

#include "tests/fuzz/fuzz_targets.h"

namespace quadtune::fuzz {

const std::filesystem::path& scratch_dir() {
  // One folder per process, made on first use (libFuzzer runs one input at a time).
  static const std::filesystem::path dir = [] {
    std::string t = (std::filesystem::temp_directory_path() / "quadtune-fuzz-XXXXXX").string();
    if (!::mkdtemp(t.data())) throw std::runtime_error("cannot create a scratch folder in " + t);
    const std::filesystem::path d = t;
    std::filesystem::create_directories(d / "adir");
    ::mkfifo((d / "fifo").c_str(), 0600);
    static const std::string to_remove = t;
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(to_remove, ec);
    });
    return d;
  }();
  return dir;
}

void write_file(const std::filesystem::path& path, std::string_view content) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace quadtune::fuzz
