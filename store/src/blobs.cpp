// Image blobs as files keyed by sha256, written durably (temp, fsync, rename).
#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "olivia/store/records.hpp"
#include "olivia/store/storage.hpp"

namespace olivia::store {

namespace fs = std::filesystem;

bool storage_full_errno(int err) noexcept { return err == ENOSPC || err == EDQUOT; }

void throw_write_error(const std::string& what, int err) {
  const std::string msg = what + ": " + std::strerror(err);
  if (storage_full_errno(err)) throw StorageFullError(msg, err);
  throw StoreError(ErrorKind::kIo, msg);
}

void fsync_directory(const fs::path& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

void write_file_durably(const fs::path& path, const std::string& bytes) {
  const fs::path tmp = path.string() + ".tmp";
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw_write_error("cannot create " + tmp.string(), errno);
  // On failure the partial temp file goes: on a full disk it holds the space others need.
  auto fail = [&](const std::string& what, int err) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw_write_error(what + " " + tmp.string(), err);
  };
  std::size_t off = 0;
  while (off < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + off, bytes.size() - off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail("cannot write", n < 0 ? errno : ENOSPC);  // 0 bytes written: no room
    off += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) fail("cannot fsync", errno);
  ::close(fd);
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) throw_write_error("cannot rename " + tmp.string(), ec.value());
  fsync_directory(path.parent_path());
}

BlobStore::BlobStore(fs::path root) : root_(std::move(root)) { fs::create_directories(root_); }

fs::path BlobStore::path_for(const std::string& sha) const {
  bool ok = sha.size() == 64;
  for (char ch : sha) ok = ok && ((ch >= '0' && ch <= '9') || (ch >= 'a' && ch <= 'f'));
  if (!ok) throw StoreError(ErrorKind::kInvalidArgument, "not a sha256 hex digest: '" + sha.substr(0, 80) + "'");
  return root_ / sha.substr(0, 2) / sha;
}

bool BlobStore::exists(const std::string& sha) const {
  std::error_code ec;
  return fs::is_regular_file(path_for(sha), ec);
}

void BlobStore::put(const std::string& sha, const std::string& bytes) const {
  const auto p = path_for(sha);
  std::error_code ec;
  if (fs::is_regular_file(p, ec) && static_cast<std::size_t>(fs::file_size(p, ec)) == bytes.size()) return;
  fs::create_directories(p.parent_path(), ec);
  if (ec) throw_write_error("cannot create " + p.parent_path().string(), ec.value());
  write_file_durably(p, bytes);
}

std::string BlobStore::get(const std::string& sha) const {
  std::ifstream in(path_for(sha), std::ios::binary);
  if (!in) throw StoreError(ErrorKind::kNotFound, "blob " + sha + " is missing");
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

void BlobStore::remove(const std::string& sha) const {
  std::error_code ec;
  fs::remove(path_for(sha), ec);
}

std::string floats_to_blob(const std::vector<float>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
}

std::vector<float> blob_to_floats(const std::string& b) {
  std::vector<float> v(b.size() / sizeof(float));
  if (!v.empty()) std::memcpy(v.data(), b.data(), v.size() * sizeof(float));
  return v;
}

WriteProbe probe_write(const fs::path& dir) {
  const fs::path probe = dir / (".probe-" + std::to_string(::getpid()));
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int err = errno;
    return {err, "cannot create files in " + dir.string() + ": " + std::strerror(err)};
  }
  const ssize_t n = ::write(fd, "x", 1);
  const int err = n == 1 ? 0 : n < 0 ? errno : ENOSPC;
  ::close(fd);
  ::unlink(probe.c_str());
  if (err == 0) return {};
  return {err, "cannot write to " + dir.string() + ": " + std::strerror(err)};
}

std::optional<std::uint64_t> free_bytes(const fs::path& dir) {
  struct statvfs s {};
  if (::statvfs(dir.c_str(), &s) != 0) return std::nullopt;
  return static_cast<std::uint64_t>(s.f_bavail) * static_cast<std::uint64_t>(s.f_frsize);
}

std::string BlobStore::probe_writable() const { return probe_write(root_).message; }

}  // namespace olivia::store
