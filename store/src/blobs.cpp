// Image blobs as files keyed by sha256, written durably (temp, fsync, rename).
#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "olivia/store/blobs.hpp"

#include "olivia/base/file_io.hpp"
#include "olivia/store/storage.hpp"
#include "sql.hpp"

namespace olivia::store {

namespace fs = std::filesystem;

bool storage_full_errno(int err) noexcept {
  return err == ENOSPC || err == EDQUOT;
}

void throw_write_error(const std::string& what, int err) {
  const std::string msg = what + ": " + std::strerror(err);
  if (storage_full_errno(err)) throw StorageFullError(msg, err);
  throw StoreError(ErrorKind::kIo, msg);
}

namespace {

// base's durable write, its errors as the store's: a full disk is a StorageFullError.
void write_file_durably(const fs::path& path, const std::string& bytes) {
  try {
    write_file_atomic(path, bytes);
  } catch (const IoError& e) {
    if (storage_full_errno(e.os_error())) throw StorageFullError(e.what(), e.os_error());
    throw StoreError(ErrorKind::kIo, e.what());
  }
}

}  // namespace

BlobStore::BlobStore(fs::path root) : root_(std::move(root)) {
  fs::create_directories(root_);
}

fs::path BlobStore::path_for(const std::string& sha) const {
  bool ok = sha.size() == 64;
  for (char ch : sha) ok = ok && ((ch >= '0' && ch <= '9') || (ch >= 'a' && ch <= 'f'));
  if (!ok)
    throw StoreError(ErrorKind::kInvalidArgument,
                     "not a sha256 hex digest: '" + sha.substr(0, 80) + "'");
  return root_ / sha.substr(0, 2) / sha;
}

bool BlobStore::exists(const std::string& sha) const {
  std::error_code ec;
  return fs::is_regular_file(path_for(sha), ec);
}

void BlobStore::put(const std::string& sha, const std::string& bytes) const {
  const auto p = path_for(sha);
  std::error_code ec;
  if (fs::is_regular_file(p, ec) && static_cast<std::size_t>(fs::file_size(p, ec)) == bytes.size())
    return;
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

std::string BlobStore::probe_writable() const {
  return probe_write(root_).message;
}

}  // namespace olivia::store
