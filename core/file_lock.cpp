#include "core/file_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "core/error.h"
#include "core/file_util.h"

namespace hs {
namespace fs = std::filesystem;

PidLockFile::PidLockFile(const fs::path& file, const std::string& what, std::chrono::milliseconds wait) : file_(file) {
  EnsureDirectory(file.parent_path());
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw InputError(Concat(what, ": cannot open the lock file ", file.string(), ": ", std::strerror(errno)));
  const auto until = std::chrono::steady_clock::now() + wait;
  while (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    if (e != EWOULDBLOCK || std::chrono::steady_clock::now() >= until) {
      ::close(fd_);
      if (e != EWOULDBLOCK) throw InputError(Concat(what, ": cannot lock ", file.string(), ": ", std::strerror(e)));
      const int holder = HolderPid(file);
      throw InputError(Concat(what, " is in use by process ", holder > 0 ? std::to_string(holder) : "(pid not written yet)",
                              " (lock file ", file.string(), wait.count() > 0 ? Concat(", waited ", wait.count(), " ms") : "",
                              "): stop that process first, or let its running jobs finish"));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    const int e = errno;
    ::close(fd_);
    throw InputError(Concat(what, ": cannot write the lock file ", file.string(), ": ", std::strerror(e)));
  }
}

PidLockFile::~PidLockFile() { Release(); }

void PidLockFile::Release() {
  if (fd_ >= 0) ::close(fd_);  // the pid stays: HolderPid only matters while the lock is held
  fd_ = -1;
}

int PidLockFile::HolderPid(const fs::path& file) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return 0;
  try {
    return std::max(0, std::atoi(ReadTextFile(file).c_str()));
  } catch (const std::exception&) {
    return 0;
  }
}

DirectoryLock::DirectoryLock(const fs::path& folder, const std::string& what) {
  fd_ = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd_ < 0) throw InputError(Concat(what, ": cannot open ", folder.string(), ": ", std::strerror(errno)));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    ::close(fd_);
    if (e == EWOULDBLOCK)
      throw InputError(Concat(what, " is in use by another run (a `handstation scan`, or a job of `handstation serve`): let it finish first"));
    throw InputError(Concat(what, ": cannot lock ", folder.string(), ": ", std::strerror(e)));
  }
}

DirectoryLock::~DirectoryLock() {
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace hs
