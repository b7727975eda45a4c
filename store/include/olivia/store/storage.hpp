// A full file system as a named condition: a write the OS refused for want of space
// (ENOSPC, or EDQUOT over a quota; SQLite's SQLITE_FULL) throws StorageFullError, so the
// daemon answers 507 instead of an internal error; the free space of the data
// directory for /metrics and /readyz. Nothing here is sticky: every write tries again.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "olivia/store/database.hpp"

namespace olivia::store {

class StorageFullError : public StoreError {
 public:
  // `os_error`: the errno the OS gave (ENOSPC, EDQUOT), 0 when only SQLite said "full".
  StorageFullError(const std::string& message, int os_error)
      : StoreError(ErrorKind::kIo, message), os_error_(os_error) {}
  int os_error() const noexcept { return os_error_; }

 private:
  int os_error_;
};

// True for the errno values of a full file system or an exhausted quota.
bool storage_full_errno(int err) noexcept;

// Throws StorageFullError when `err` says the file system is full, else StoreError(kIo);
// the message is what + ": " + strerror(err).
[[noreturn]] void throw_write_error(const std::string& what, int err);

// What a one-byte write into `dir` says now: os_error 0 and an empty message when a
// file can be created, written and removed there.
struct WriteProbe {
  int os_error = 0;
  std::string message;
  bool ok() const { return message.empty(); }
  bool full() const { return storage_full_errno(os_error); }
};
WriteProbe probe_write(const std::filesystem::path& dir);

// Bytes an unprivileged writer may still use on the file system of `dir` (statvfs:
// f_bavail * f_frsize), or nullopt when statvfs fails.
std::optional<std::uint64_t> free_bytes(const std::filesystem::path& dir);

}  // namespace olivia::store
