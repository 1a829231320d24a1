#pragma once
// Exclusive flock(2) locks, released when the object goes or the process ends, however it
// ends (the kernel drops a flock lock with its last file descriptor; the descriptors are
// close-on-exec, so no child process keeps one).
//
//   PidLockFile lock(data / "serve.lock", "data folder " + data.string());  // one serve per data folder
//   DirectoryLock session_lock(folder, "scan session " + folder.string());  // one run per session
#include <chrono>
#include <filesystem>
#include <string>

namespace hs {

// A lock file that holds its holder's pid (the file stays after the lock is released).
class PidLockFile {
 public:
  // Takes the lock on `file` (created if missing), waiting up to `wait` while another process
  // (or another lock object of this one) holds it. InputError naming `what`, the file and the
  // holder's pid when it is still held then.
  PidLockFile(const std::filesystem::path& file, const std::string& what,
              std::chrono::milliseconds wait = std::chrono::milliseconds(0));
  ~PidLockFile();
  void Release();  // before the destructor (nothing when released already)
  PidLockFile(const PidLockFile&) = delete;
  PidLockFile& operator=(const PidLockFile&) = delete;

  // The pid written in `file`, 0 when there is none.
  static int HolderPid(const std::filesystem::path& file);
  const std::filesystem::path& file() const { return file_; }

 private:
  std::filesystem::path file_;
  int fd_ = -1;
};

// A lock on a folder's own directory entry: nothing is written into the folder, so the
// holder's pid is not known.
class DirectoryLock {
 public:
  // InputError naming `what` when another process (or another lock object) holds it.
  DirectoryLock(const std::filesystem::path& folder, const std::string& what);
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace hs
