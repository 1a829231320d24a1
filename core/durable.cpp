#include "core/durable.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.h"

namespace hs {

namespace fs = std::filesystem;

namespace {

// fsync of an open file or folder; `what` is "file" or "folder", for the message.
void SyncPath(const fs::path& path, int open_flags, const char* what) {
  const int fd = ::open(path.c_str(), open_flags | O_RDONLY | O_CLOEXEC);
  if (fd < 0)
    throw InputError(Concat("cannot open ", what, " ", path, " to sync it to disk: ", std::strerror(errno)));
  int rc;
  do {
    rc = ::fsync(fd);
  } while (rc != 0 && errno == EINTR);
  const int error = errno;
  ::close(fd);
  // EINVAL: a file system that cannot sync this kind of file; there is nothing more to do.
  if (rc != 0 && error != EINVAL)
    throw InputError(Concat("syncing ", what, " ", path, " to disk failed: ", std::strerror(error)));
}

fs::path ParentOrDot(const fs::path& p) {
  const fs::path parent = p.parent_path();
  return parent.empty() ? fs::path(".") : parent;
}

}  // namespace

void SyncFile(const fs::path& file) { SyncPath(file, 0, "file"); }

void SyncDirectory(const fs::path& dir) { SyncPath(dir, O_DIRECTORY, "folder"); }

void SyncTree(const fs::path& root) {
  std::error_code ec;
  const fs::file_status status = fs::symlink_status(root, ec);
  if (ec || !fs::exists(status))
    throw InputError(Concat("cannot sync ", root, " to disk: ", ec ? ec.message() : "no such file or folder"));
  if (!fs::is_directory(status)) {
    if (fs::is_regular_file(status)) SyncFile(root);
    return;
  }
  for (fs::recursive_directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::file_status s = it->symlink_status(ec);
    if (ec) break;
    if (fs::is_regular_file(s)) SyncFile(it->path());
    else if (fs::is_directory(s)) SyncDirectory(it->path());
  }
  if (ec) throw InputError(Concat("cannot list ", root, " to sync it to disk: ", ec.message()));
  SyncDirectory(root);
}

void RenameDurably(const fs::path& from, const fs::path& to) {
  SyncTree(from);
  std::error_code ec;
  fs::rename(from, to, ec);
  if (ec) throw InputError(Concat("cannot rename ", from, " to ", to, ": ", ec.message()));
  SyncDirectory(ParentOrDot(to));
  if (ParentOrDot(from) != ParentOrDot(to)) SyncDirectory(ParentOrDot(from));
}

}  // namespace hs
