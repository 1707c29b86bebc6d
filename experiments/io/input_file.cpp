#include "experiments/io/input_file.h"

#include <cerrno>
#include <cstring>
#include <iomanip>
#include <sstream>

#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <unistd.h>

#include "experiments/io/toml_section.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using toml_section::shown;

std::string mib(std::uintmax_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }

// What a path that is not a regular file is.
std::string file_kind(mode_t m) {
  if (S_ISDIR(m)) return "a directory";
  if (S_ISFIFO(m)) return "a FIFO";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISSOCK(m)) return "a socket";
  return "a special file";
}

// Why an input file could not be read: "found <found>, expected <expected>".
struct FileProblem {
  std::string found, expected;
};

// Reads a whole input file. The path must name a regular file (after symbolic links) of at most
// `max_bytes`: it is examined with stat() before it is opened, opened with O_NONBLOCK (a FIFO or a
// device swapped in after the stat cannot block the open), and checked again with fstat() on the
// descriptor (same file, still regular) before a byte is read. A directory never reads as empty.
std::string read_input(const fs::path& p, const std::string& what, std::uintmax_t max_bytes,
                       FileProblem* problem) {
  const std::string expected = what + " (a regular file of at most " + mib(max_bytes) + ")";
  auto fail = [&](std::string found) {
    *problem = {std::move(found), expected};
    return std::string();
  };
  auto sys = [](int e) { return std::string(std::strerror(e)); };
  if (p.empty()) return fail("an empty path");
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) {
    const int e = errno;
    if (e == ENOENT) return fail("no such file");
    if (e == ENOTDIR) return fail("no such file (a part of the path is not a directory)");
    return fail("a path that cannot be examined (" + sys(e) + ")");
  }
  if (!S_ISREG(st.st_mode)) return fail(file_kind(st.st_mode));
  if (static_cast<std::uintmax_t>(st.st_size) > max_bytes)
    return fail("a file of " + std::to_string(st.st_size) + " bytes");
  const int fd = ::open(p.c_str(), O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) return fail("a file that cannot be opened (" + sys(errno) + ")");
  struct stat st2 {};
  if (::fstat(fd, &st2) != 0 || !S_ISREG(st2.st_mode) || st2.st_dev != st.st_dev || st2.st_ino != st.st_ino) {
    ::close(fd);
    return fail(S_ISREG(st2.st_mode) ? std::string("a file replaced while it was opened")
                                     : file_kind(st2.st_mode));
  }
  std::string out;
  out.reserve(static_cast<std::size_t>(st2.st_size));
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      return fail("a file that cannot be read (" + sys(e) + ")");
    }
    if (n == 0) break;
    out.append(buf, static_cast<std::size_t>(n));
    if (out.size() > max_bytes) {
      ::close(fd);
      return fail("a file growing beyond " + mib(max_bytes) + " while it was read");
    }
  }
  ::close(fd);
  problem->found.clear();
  return out;
}

// read_input for a path the user gave directly: "<path>: found X, expected Y".
std::string read_input_or_throw(const fs::path& p, const std::string& what, std::uintmax_t max_bytes) {
  FileProblem pr;
  std::string text = read_input(p, what, max_bytes, &pr);
  if (!pr.found.empty()) throw ConfigError(p.string() + ": found " + pr.found + ", expected " + pr.expected);
  return text;
}

}  // namespace

std::string read_input_for_key(const fs::path& p, const std::string& what, std::uintmax_t max_bytes,
                               const std::string& at, const std::string& key, const std::string& value) {
  FileProblem pr;
  std::string text = read_input(p, what, max_bytes, &pr);
  if (!pr.found.empty())
    throw ConfigError(at + ": " + key + ": found " + shown(value) + " (" + p.string() + ": " + pr.found +
                      "), expected " + pr.expected);
  return text;
}

std::string read_text_file(const std::filesystem::path& p, const std::string& what) {
  return read_input_or_throw(p, what, kMaxTextFileBytes);
}

std::string read_csv_file(const std::filesystem::path& p, const std::string& what) {
  return read_input_or_throw(p, what, kMaxCsvFileBytes);
}

std::string sha256_hex(const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(data.data(), data.size(), md, &len, EVP_sha256(), nullptr);
  std::ostringstream o;
  for (unsigned int i = 0; i < len; ++i)
    o << std::hex << std::setw(2) << std::setfill('0') << static_cast<int>(md[i]);
  return o.str();
}

}  // namespace quadtune
