// A command's output folder, crash-consistent (docs/outputs.md, "Output folders"):
//   - a lock `.<name>.lock` beside the folder (flock, released by the kernel when the process
//     dies) refuses a second writer;
//   - every file is written into a fresh private (0700) sibling `.<name>.staging-XXXXXX` (mkdtemp),
//     through a descriptor of that folder opened when it was made (path());
//   - the parent folder may not be one that every user can write without the sticky bit;
//   - commit() writes manifest.json (with the SHA-256 of every file it vouches for) last, then
//     swaps the staging folder for the final one in one rename (renameat2 RENAME_EXCHANGE), so
//     the folder shows the previous complete result or the new one, never a mixture;
//   - a run killed before commit() leaves only a staging folder, which the next run removes.
// An existing folder is replaced only when it is empty or holds exactly the files its
// manifest.json lists, each with the SHA-256 it records (a quadtune result nobody changed since),
// checked when the folder is opened and again at the swap: a folder of the user's own, a forged
// manifest or a file added or edited is never swapped away. A run removes only its own leftovers.
#pragma once

#include <filesystem>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace quadtune {

// The name of a sibling of the folder `name` -- its lock (".lock"), staging (".staging-") and
// resume (".resume") folders: "." + name + suffix, or, when that could exceed NAME_MAX (names of
// more than 222 bytes), "." + the name's first 205 bytes + "~" + 16 hex digits of its SHA-256 +
// suffix, so that every legal folder name has legal siblings.
std::string sibling_name(const std::string& name, std::string_view suffix);

// The folder cannot be used (locked by another writer, not a quadtune folder): exit code 2.
class OutputFolderError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class OutputFolder {
 public:
  // Throws OutputFolderError (user error) or std::runtime_error (I/O).
  explicit OutputFolder(std::filesystem::path dir);
  ~OutputFolder();
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  const std::filesystem::path& dir() const { return dir_; }
  // Where a file of the result is written before commit(): a path through the staging folder's
  // open descriptor (/proc/self/fd/N/name), so every write lands in the folder this object
  // created, even if its name in the parent were replaced meanwhile; the staging folder's own
  // path where /proc is not mounted. Messages should name shown(name).
  std::filesystem::path path(const std::string& name) const { return anchor_ / name; }
  // The same file as the user would find it: <parent>/.<name>.staging-XXXXXX/name.
  std::filesystem::path shown(const std::string& name) const { return staging_ / name; }
  // Writes a complete file into the staging folder (created exclusively, never through a link).
  void write(const std::string& name, const std::string& content);
  // Records a file written by other means (path(name)); commit() hashes it.
  void add(const std::string& name);
  // Deletes a scratch file (e.g. a figure's data) and forgets it: it is not part of the result.
  void remove(const std::string& name);
  // Adds "outputs" (names, manifest.json included) and "sha256" ({name: hash}) to `manifest`,
  // writes manifest.json, then swaps the staging folder into place -- unless the folder changed
  // into one it may not replace meanwhile: then the new result is renamed to <name>.new-XXXXXX
  // and OutputFolderError names it.
  void commit(nlohmann::json manifest);

 private:
  // The staging folder's name still leads to the folder this object created (checked before it
  // is swapped into place or removed by name); check_staging_is_ours throws std::runtime_error
  // when it does not.
  bool staging_is_ours() const;
  void check_staging_is_ours() const;

  std::filesystem::path dir_, staging_, anchor_;
  std::vector<std::string> files_;
  int lock_fd_ = -1, staging_fd_ = -1;
  unsigned long long staging_dev_ = 0, staging_ino_ = 0;
  bool committed_ = false;
};

// `message` with every path through a staging folder's descriptor (OutputFolder::path,
// "/proc/self/fd/N/...") shown as "<the staging folder of --out>/...": for the messages of I/O
// errors, which name files by the path they were written through.
std::string readable_paths(std::string message);

// Why quadtune may not create files in `parent` ("" when it may): a folder that every user may
// write without the sticky bit (chmod o+w, not +t) lets any of them rename and replace what
// quadtune creates there between its steps. Thrown as OutputFolderError by OutputFolder and the
// verify checkpoint.
std::string unsafe_parent(const std::filesystem::path& parent);

// The entry `p` itself (a link is not followed) is a folder (`folder`) or else a regular file,
// owned by this process's user; `dev` and `ino`, when given, receive its device and inode.
bool owned_by_user(const std::filesystem::path& p, bool folder, unsigned long long* dev = nullptr,
                   unsigned long long* ino = nullptr);

// SHA-256 of a file's contents (hex).
std::string file_sha256(const std::filesystem::path& p);

// The primitives of the resume records (verify's checkpoint, tune's evaluations.txt), which write
// through a descriptor they keep: "what: <strerror(errno)>"; fsync of a folder (best effort, so
// that a rename or a new name in it survives a crash); every byte of `data` written to `fd`
// (retrying EINTR; std::runtime_error naming `shown`); a file's bytes ("" when it cannot be read).
std::string sys_error(const std::string& what);
void fsync_dir(const std::filesystem::path& dir);
void write_all(int fd, const std::string& data, const std::filesystem::path& shown);
std::string read_bytes(const std::filesystem::path& p);
// Whether `dir` is a resume folder of this user's that may be replaced: a real folder owned by
// the user holding nothing but regular files named in `files` and the temporary files AtomicFile
// leaves when a kill cuts a write of one of `atomic` short (".<name>.tmp-" and 6 characters),
// which are added to `temporaries` when given. A folder of the user's that merely has the name is
// not one.
bool is_own_resume_folder(const std::filesystem::path& dir, std::initializer_list<std::string_view> files,
                          std::initializer_list<std::string_view> atomic,
                          std::vector<std::filesystem::path>* temporaries = nullptr);

}  // namespace quadtune
