#include "experiments/io/output_folder.h"

#include "experiments/io/config.h"
#include "experiments/io/toml_section.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>
#include <system_error>
#include <thread>

#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

namespace quadtune {
namespace fs = std::filesystem;

std::string sys_error(const std::string& what) { return what + ": " + std::strerror(errno); }

void fsync_dir(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

void write_all(int fd, const std::string& data, const fs::path& shown) {
  std::size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(sys_error(shown.string() + ": write failed"));
    }
    done += static_cast<std::size_t>(n);
  }
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream b;
  b << in.rdbuf();
  return b.str();
}

namespace {

void fsync_path(const fs::path& p, int flags) {
  const int fd = ::open(p.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

// Why quadtune may not replace the folder ("" when it may): it may when the folder is empty, or
// holds exactly the files its manifest.json lists, each with the SHA-256 the manifest records: a
// result quadtune wrote and nobody changed since. A forged manifest ({"tool": {"name":
// "quadtune"}} alone), a file the user added (notes.txt, analysis/plot.py) or edited all fail, so
// nothing of the user's is ever swapped away.
std::string not_replaceable(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_empty(dir, ec) && !ec) return "";
  nlohmann::json j;
  {
    std::ifstream in(dir / "manifest.json");
    if (!in) return "is not empty and holds no quadtune manifest.json";
    try {
      j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception&) {
      return "holds a manifest.json that is not JSON";
    }
  }
  if (!j.is_object() || !j.contains("tool") || !j["tool"].is_object() ||
      j["tool"].value("name", std::string()) != "quadtune")
    return "holds a manifest.json that quadtune did not write";
  if (!j.contains("outputs") || !j["outputs"].is_array() || !j.contains("sha256") || !j["sha256"].is_object())
    return "holds a manifest.json without the list of its files and their SHA-256";
  std::set<std::string> listed;
  for (const auto& o : j["outputs"])
    if (o.is_string()) listed.insert(o.get<std::string>());
  std::vector<std::string> unlisted;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    const fs::file_status st = it->symlink_status();
    if (fs::is_directory(st)) continue;
    const std::string rel = fs::relative(it->path(), dir).generic_string();
    if (!fs::is_regular_file(st) || !listed.count(rel)) unlisted.push_back(rel);
  }
  if (ec) return "cannot be listed (" + ec.message() + ")";
  if (!unlisted.empty()) {
    std::sort(unlisted.begin(), unlisted.end());
    std::string names;
    for (std::size_t i = 0; i < std::min<std::size_t>(unlisted.size(), 5); ++i)
      names += (i ? ", " : "") + toml_section::shown(unlisted[i]);
    if (unlisted.size() > 5) names += " and " + std::to_string(unlisted.size() - 5) + " more";
    return "holds files its manifest.json does not list (" + names + ")";
  }
  for (const auto& [name, sum] : j["sha256"].items()) {
    if (!listed.count(name)) continue;  // only the files of the folder (a forged name is not read)
    const fs::path f = dir / name;
    if (!fs::is_regular_file(fs::symlink_status(f))) continue;  // deleted since: nothing to lose
    if (!sum.is_string() || file_sha256(f) != sum.get<std::string>())
      return "holds " + toml_section::shown(name) + ", changed since quadtune wrote it (its SHA-256 differs)";
  }
  return "";
}

// A staging folder of a killed run of this output: exactly prefix + mkdtemp's 6 characters, a
// real folder, owned by this user. Not a longer name that starts alike (the staging folder of
// another output, ".o.staging-x.staging-AB12cd" for --out o.staging-x) or a folder of the user's.
bool own_leftover(const fs::directory_entry& e, const std::string& prefix) {
  const std::string f = e.path().filename().string();
  if (f.size() != prefix.size() + 6 || f.compare(0, prefix.size(), prefix) != 0) return false;
  if (!std::all_of(f.end() - 6, f.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)); }))
    return false;
  return owned_by_user(e.path(), true);
}

}  // namespace

// The start of a path through an open descriptor (Linux's /proc magic links).
constexpr std::string_view kDescriptorPaths = "/proc/self/fd/";

std::string readable_paths(std::string message) {
  for (std::size_t at = message.find(kDescriptorPaths); at != std::string::npos;
       at = message.find(kDescriptorPaths, at)) {
    std::size_t end = at + kDescriptorPaths.size();
    while (end < message.size() && message[end] >= '0' && message[end] <= '9') ++end;
    message.replace(at, end - at, "<the staging folder of --out>");
  }
  return message;
}

std::string unsafe_parent(const fs::path& parent) {
  struct stat st {};
  if (::stat(parent.c_str(), &st) != 0) return "";  // reported by whatever then fails to create
  if ((st.st_mode & S_IWOTH) && !(st.st_mode & S_ISVTX))
    return parent.string() +
           ": every user may write this folder and it has no sticky bit (chmod o+w without +t), so "
           "any of them could replace what quadtune writes there; choose an --out in a folder only you "
           "(or your group) can write, or set its sticky bit (chmod +t)";
  return "";
}

bool is_own_resume_folder(const fs::path& dir, std::initializer_list<std::string_view> files,
                          std::initializer_list<std::string_view> atomic,
                          std::vector<fs::path>* temporaries) {
  if (!owned_by_user(dir, true)) return false;
  std::error_code ec;
  for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
    const std::string f = it->path().filename().string();
    bool tmp = false;
    for (std::string_view a : atomic) {
      const std::string prefix = "." + std::string(a) + ".tmp-";
      tmp = tmp || (f.size() == prefix.size() + 6 && f.rfind(prefix, 0) == 0);
    }
    const bool named = std::find(files.begin(), files.end(), std::string_view(f)) != files.end();
    if (!(named || tmp) || !fs::is_regular_file(it->symlink_status())) return false;
    if (tmp && temporaries) temporaries->push_back(it->path());
  }
  return !ec;
}

bool owned_by_user(const fs::path& p, bool folder, unsigned long long* dev, unsigned long long* ino) {
  struct stat st {};
  if (::lstat(p.c_str(), &st) != 0 || st.st_uid != ::geteuid()) return false;
  if (folder ? !S_ISDIR(st.st_mode) : !S_ISREG(st.st_mode)) return false;
  if (dev) *dev = st.st_dev;
  if (ino) *ino = st.st_ino;
  return true;
}

std::string file_sha256(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error(p.string() + ": cannot read to hash it");
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  char buf[1 << 16];
  while (in) {
    in.read(buf, sizeof buf);
    EVP_DigestUpdate(ctx, buf, static_cast<std::size_t>(in.gcount()));
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx, md, &len);
  EVP_MD_CTX_free(ctx);
  std::ostringstream o;
  for (unsigned int i = 0; i < len; ++i)
    o << std::hex << std::setw(2) << std::setfill('0') << static_cast<int>(md[i]);
  return o.str();
}

std::string sibling_name(const std::string& name, std::string_view suffix) {
  // The longest suffix used is ".staging-XXXXXX" (15): names up to NAME_MAX keep their siblings
  // within it by a hash of the name in place of its tail.
  constexpr std::size_t kRoom = 255 - 1 - 16;  // NAME_MAX - "." - the longest suffix and a little
  if (name.size() <= kRoom - 16) return "." + name + std::string(suffix);
  return "." + name.substr(0, kRoom - 16 - 17) + "~" + sha256_hex(name).substr(0, 16) + std::string(suffix);
}

OutputFolder::OutputFolder(fs::path dir) : dir_(std::move(dir)) {
  if (dir_.filename().empty()) dir_ = dir_.parent_path();  // "out/" -> "out"
  const fs::path parent = dir_.has_parent_path() ? dir_.parent_path() : fs::path(".");
  const std::string name = dir_.filename().string();
  if (name.empty() || name == "." || name == "..")
    throw OutputFolderError(dir_.string() + ": --out must name a folder (not \".\" or \"..\")");
  if (name.size() > 255)
    throw OutputFolderError(dir_.string().substr(0, 60) + "...: --out's last component has " +
                            std::to_string(name.size()) + " bytes, expected at most 255 (NAME_MAX)");
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw std::runtime_error(parent.string() + ": cannot create: " + ec.message());
  if (const std::string why = unsafe_parent(parent); !why.empty()) throw OutputFolderError(why);
  if (fs::exists(fs::symlink_status(dir_)) && !fs::is_directory(fs::symlink_status(dir_)))
    throw OutputFolderError(dir_.string() +
                            ": exists and is not a folder (a file or a link); choose another --out");
  if (fs::is_directory(fs::symlink_status(dir_))) {
    const std::string why = not_replaceable(dir_);
    if (!why.empty())
      throw OutputFolderError(dir_.string() + ": exists and " + why +
                              "; refusing to replace it (move those files away or choose another --out)");
  }

  const fs::path lock = parent / sibling_name(name, ".lock");
  lock_fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (lock_fd_ < 0) throw std::runtime_error(sys_error(lock.string() + ": cannot open the lock file"));
  struct stat lst {};
  if (::fstat(lock_fd_, &lst) != 0 || !S_ISREG(lst.st_mode) || lst.st_uid != ::geteuid()) {
    ::close(lock_fd_);
    lock_fd_ = -1;
    throw OutputFolderError(lock.string() +
                            ": is not a lock file of this user (another user's file, or not a regular "
                            "file); refusing to use it (remove it or choose another --out)");
  }
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(lock_fd_);
    lock_fd_ = -1;
    throw OutputFolderError(dir_.string() + ": another quadtune command is writing this folder (" +
                            lock.string() + " is locked); wait for it or choose another --out");
  }
  // We hold the lock: staging folders of this output left by killed runs are ours to remove.
  const std::string prefix = sibling_name(name, ".staging-");
  // A child of a killed run (gnuplot) may still be finishing a file there: retry briefly.
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    if (!own_leftover(e, prefix)) continue;
    for (int attempt = 0; attempt < 50 && fs::exists(fs::symlink_status(e.path())); ++attempt) {
      if (attempt > 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      fs::remove_all(e.path(), ec);
    }
  }

  std::string templ = (parent / (prefix + "XXXXXX")).string();
  if (!::mkdtemp(templ.data()))
    throw std::runtime_error(sys_error(parent.string() + ": cannot create a staging folder"));
  staging_ = templ;
  // The folder just made, by descriptor: private (0700) and this user's, so nobody else can
  // create a name inside it; every file goes through the descriptor (path()), not the name.
  staging_fd_ = ::open(staging_.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
  struct stat st {};
  if (staging_fd_ < 0 || ::fstat(staging_fd_, &st) != 0 || st.st_uid != ::geteuid() ||
      (st.st_mode & 0077) != 0)
    throw std::runtime_error(sys_error(staging_.string() + ": cannot open the staging folder just made"));
  staging_dev_ = st.st_dev;
  staging_ino_ = st.st_ino;
  anchor_ = std::string(kDescriptorPaths) + std::to_string(staging_fd_);
  struct stat at {};
  if (::stat(anchor_.c_str(), &at) != 0 || at.st_dev != st.st_dev || at.st_ino != st.st_ino)
    anchor_ = staging_;  // no /proc: by name, in the private folder
}

bool OutputFolder::staging_is_ours() const {
  struct stat st {};
  return ::lstat(staging_.c_str(), &st) == 0 && st.st_dev == staging_dev_ && st.st_ino == staging_ino_;
}

void OutputFolder::check_staging_is_ours() const {
  if (!staging_is_ours())
    throw std::runtime_error(staging_.string() +
                             ": is no longer the staging folder this command made (renamed or replaced "
                             "by someone else while it ran); the result is not moved into place");
}

OutputFolder::~OutputFolder() {
  if (!committed_ && staging_fd_ >= 0 && staging_is_ours()) {  // not what replaced its name
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
  if (staging_fd_ >= 0) ::close(staging_fd_);
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

void OutputFolder::write(const std::string& name, const std::string& content) {
  const fs::path p = shown(name);
  const int fd =
      ::openat(staging_fd_, name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(sys_error(p.string() + ": cannot create"));
  std::size_t done = 0;
  while (done < content.size()) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string msg = sys_error(p.string() + ": write failed");
      ::close(fd);
      throw std::runtime_error(msg);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0)
    throw std::runtime_error(sys_error(p.string() + ": flush failed"));
  add(name);
}

void OutputFolder::add(const std::string& name) {
  for (const auto& f : files_)
    if (f == name) return;
  files_.push_back(name);
}

void OutputFolder::remove(const std::string& name) {
  std::error_code ec;
  fs::remove(path(name), ec);
  files_.erase(std::remove(files_.begin(), files_.end(), name), files_.end());
}

void OutputFolder::commit(nlohmann::json manifest) {
  nlohmann::json outputs = nlohmann::json::array(), sums = nlohmann::json::object();
  for (const auto& f : files_) {
    outputs.push_back(f);
    sums[f] = file_sha256(path(f));
  }
  outputs.push_back("manifest.json");
  manifest["outputs"] = outputs;
  manifest["sha256"] = sums;
  write("manifest.json", manifest.dump(2) + "\n");
  // mkdtemp made it private (0700); the result is an ordinary folder (0755 less the umask).
  const mode_t mask = ::umask(0);
  ::umask(mask);
  ::fchmod(staging_fd_, 0755 & ~mask);
  ::fsync(staging_fd_);
  check_staging_is_ours();
  if (fs::exists(fs::symlink_status(dir_))) {
    // The decision again, on what is there now (under the lock, so no other quadtune command
    // changed it): a folder of the user's that appeared, or files added, while the command ran
    // are kept, and the new result goes beside them under a name that is printed.
    const std::string why = fs::is_directory(fs::symlink_status(dir_)) ? not_replaceable(dir_)
                                                                       : "is not a folder (a file or a link)";
    if (!why.empty()) {
      const std::string name = dir_.filename().string(), staging = staging_.filename().string();
      const std::string suffix = ".new-" + staging.substr(staging.size() - 6);  // mkdtemp's characters
      const fs::path kept = dir_.parent_path() /
                            (name.size() + suffix.size() <= 255 ? name + suffix : sibling_name(name, suffix));
      if (::rename(staging_.c_str(), kept.c_str()) != 0)
        throw std::runtime_error(sys_error(kept.string() + ": cannot keep the new result"));
      committed_ = true;
      throw OutputFolderError(dir_.string() + " " + why +
                              " now (it changed while the command ran); refusing to "
                              "replace it. The new result is in " +
                              kept.string());
    }
    // Atomic swap: the final name holds the old result or the new one at every instant.
    if (::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, dir_.c_str(), RENAME_EXCHANGE) != 0)
      throw std::runtime_error(sys_error(dir_.string() + ": cannot swap the new result into place"));
    committed_ = true;
    std::error_code ec;
    fs::remove_all(staging_, ec);  // now holds the previous result
  } else {
    if (::rename(staging_.c_str(), dir_.c_str()) != 0)
      throw std::runtime_error(sys_error(dir_.string() + ": cannot move the new result into place"));
    committed_ = true;
  }
  fsync_path(dir_.has_parent_path() ? dir_.parent_path() : fs::path("."), O_RDONLY | O_DIRECTORY);
}

}  // namespace quadtune
