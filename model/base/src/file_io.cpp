#include "olivia/base/file_io.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>

#include "olivia/base/error.hpp"

namespace olivia {

namespace {

// Closes a descriptor on every way out of a scope.
struct FdCloser {
  int fd;
  ~FdCloser() { ::close(fd); }
};

// `what` is a view so that fail("...", path, errno) reads errno before anything allocates.
[[noreturn]] void fail(std::string_view what, const std::filesystem::path& path, int err) {
  throw IoError(std::string(what) + " " + path.string() + ": " + std::strerror(err), err);
}

// Opens for writing (created 0644 before the umask, truncated); throws on failure.
int open_for_write(const std::filesystem::path& path) {
  int fd;
  do {
    fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  } while (fd < 0 && errno == EINTR);
  if (fd < 0) fail("cannot create", path, errno);
  return fd;
}

// Writes all of `bytes` to `fd`, fsyncs and closes it. On failure the descriptor is
// closed and the errno returned with what failed; 0 on success.
int write_sync_close(int fd, std::string_view bytes, const char** what) {
  std::size_t off = 0;
  int err = 0;
  while (off < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + off, bytes.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      err = n < 0 ? errno : ENOSPC;  // 0 bytes written: no room
      *what = "cannot write";
      break;
    }
    off += static_cast<std::size_t>(n);
  }
  if (err == 0 && ::fsync(fd) != 0) {
    err = errno;
    *what = "cannot fsync";
  }
  // close() after a successful fsync can still report a deferred error (NFS, quotas).
  if (::close(fd) != 0 && err == 0) {
    err = errno;
    *what = "cannot close";
  }
  return err;
}

}  // namespace

void write_file_atomic(const std::filesystem::path& path, std::string_view bytes) {
  static std::atomic<unsigned long> counter{0};
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1));
  const int fd = open_for_write(tmp);
  const char* what = "";
  if (const int err = write_sync_close(fd, bytes, &what); err != 0) {
    ::unlink(tmp.c_str());
    fail(what, tmp, err);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail("cannot rename " + tmp.string() + " to", path, err);
  }
  fsync_directory(path.parent_path());
}

void write_file_synced(const std::filesystem::path& path, std::string_view bytes) {
  const int fd = open_for_write(path);
  const char* what = "";
  if (const int err = write_sync_close(fd, bytes, &what); err != 0) fail(what, path, err);
}

void fsync_file(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail("cannot open", path, errno);
  FdCloser closer{fd};
  if (::fsync(fd) != 0) fail("cannot fsync", path, errno);
}

void fsync_directory(const std::filesystem::path& dir) {
  const std::filesystem::path d = dir.empty() ? std::filesystem::path(".") : dir;
  const int fd = ::open(d.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

std::string read_file(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail("cannot open", path, errno);
  FdCloser closer{fd};
  std::string out;
  struct stat st {};
  if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0)
    out.reserve(static_cast<std::size_t>(st.st_size));
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) fail("cannot read", path, errno);
    if (n == 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

}  // namespace olivia
