// The project's one error base. Every library throws a subclass of olivia::Error
// carrying an ErrorKind; the HTTP layer maps kinds to status codes in one table
// (http_error_info, server/src/http_types.cpp). Nothing below main() calls exit().
#pragma once

#include <stdexcept>
#include <string>

namespace olivia {

enum class ErrorKind {
  kInvalidArgument,  // bad input from a caller: 400
  kUnauthorized,     // 401
  kForbidden,        // 403
  kNotFound,         // 404
  kConflict,         // 409
  kTooLarge,         // 413
  kUnsupported,      // 415
  kOverloaded,       // 429/503 with Retry-After
  kUnavailable,      // 503 (not ready, draining)
  kCorrupt,          // a file on disk is malformed or truncated
  kIo,               // the OS refused a read or write
  kInternal,         // a bug: 500, message not shown to clients
};

class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const noexcept { return kind_; }

 private:
  ErrorKind kind_;
};

// A stable lower-case name for logs ("invalid_argument", "not_found", ...).
const char* error_kind_name(ErrorKind kind) noexcept;

// The OS refused a read or a write (olivia/base/file_io.hpp): kind kIo and the errno it
// gave, so a caller can tell a full disk (ENOSPC, EDQUOT) from the rest.
class IoError : public Error {
 public:
  IoError(const std::string& message, int os_error)
      : Error(ErrorKind::kIo, message), os_error_(os_error) {}
  int os_error() const noexcept { return os_error_; }

 private:
  int os_error_;
};

}  // namespace olivia
