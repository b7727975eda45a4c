// olivia::store: the SQLite store. Every connection runs in WAL mode with
// busy_timeout and foreign keys on; writes run in BEGIN IMMEDIATE transactions;
// the schema is migrated by PRAGMA user_version, one transaction per step.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/model/error.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace olivia::store {

class StoreError : public Error {
 public:
  using Error::Error;
};

// One prepared statement. Bind parameters are 1-based, as in SQLite.
class Statement {
 public:
  Statement(sqlite3* db, std::string_view sql);
  ~Statement();
  Statement(Statement&& o) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement& operator=(Statement&&) = delete;

  Statement& bind(int i, std::int64_t v);
  Statement& bind(int i, int v) { return bind(i, static_cast<std::int64_t>(v)); }
  Statement& bind(int i, double v);
  Statement& bind(int i, std::string_view text);
  Statement& bind(int i, const char* text) { return bind(i, std::string_view(text)); }
  Statement& bind(int i, const std::string& text) { return bind(i, std::string_view(text)); }
  Statement& bind_blob(int i, const void* data, std::size_t n);
  Statement& bind_null(int i);
  Statement& bind(int i, std::nullopt_t) { return bind_null(i); }
  template <class T>
  Statement& bind(int i, const std::optional<T>& v) {
    return v ? bind(i, *v) : bind_null(i);
  }

  bool step();  // true while a row is available; false when done
  void run();   // steps to completion, ignoring rows
  void reset();

  std::int64_t col_int(int i) const;
  double col_double(int i) const;
  std::string col_text(int i) const;
  std::string col_blob(int i) const;
  bool col_is_null(int i) const;
  std::optional<std::int64_t> col_opt_int(int i) const;
  std::optional<std::string> col_opt_text(int i) const;

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

// One SQLite connection with the project's settings.
class Connection {
 public:
  Connection(const std::filesystem::path& file, bool read_only);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void exec(std::string_view sql);  // one or more statements, no rows
  Statement prepare(std::string_view sql) { return Statement(db_, sql); }
  std::int64_t last_insert_rowid() const;
  int changes() const;
  std::int64_t user_version();
  sqlite3* raw() const { return db_; }

 private:
  sqlite3* db_ = nullptr;
};

// A schema migration: the SQL that takes user_version from `version - 1` to `version`.
struct Migration {
  int version;
  const char* description;
  const char* sql;
};
const std::vector<Migration>& migrations();
int latest_schema_version();

struct DatabaseOptions {
  int busy_timeout_ms = 5000;
  int readers = 4;                 // pooled read-only connections
  bool quick_check = true;         // PRAGMA quick_check at open
  std::optional<int> target_version;  // migrate only up to this version (tests)
};

// An exclusive lock on a data directory (flock on DIR/oliviad.lock, which records the
// holder's pid), held for the object's life and released by the kernel if the process
// dies. Two daemons on one --data would each cache tokens, load models and run jobs.
// Throws StoreError(kConflict) naming the holder's pid when another process holds it.
class DataDirLock {
 public:
  explicit DataDirLock(const std::filesystem::path& dir);
  ~DataDirLock();
  DataDirLock(const DataDirLock&) = delete;
  DataDirLock& operator=(const DataDirLock&) = delete;

 private:
  int fd_ = -1;
};

// The database: one writer connection behind a mutex, a small pool of readers.
class Database {
 public:
  // Opens (creating if needed) and migrates. Throws StoreError with a clear message
  // when the file is corrupt or was written by a newer binary.
  explicit Database(const std::filesystem::path& file, DatabaseOptions options = {});
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  // Runs fn inside BEGIN IMMEDIATE ... COMMIT; rolls back if fn throws.
  template <class F>
  auto write(F&& fn) -> decltype(fn(std::declval<Connection&>()));
  // Runs fn on a read-only connection inside a read transaction (one snapshot).
  template <class F>
  auto read(F&& fn) -> decltype(fn(std::declval<Connection&>()));

  int schema_version() const { return schema_version_; }
  const std::filesystem::path& file() const { return file_; }
  std::string integrity_check();  // "ok" or SQLite's report

 private:
  class ReaderLease;
  ReaderLease lease_reader();
  void begin_write();
  void end_write(bool commit);

  std::filesystem::path file_;
  DatabaseOptions options_;
  int schema_version_ = 0;
  std::mutex write_mu_;
  std::unique_ptr<Connection> writer_;
  std::mutex readers_mu_;
  std::vector<std::unique_ptr<Connection>> idle_readers_;
};

class Database::ReaderLease {
 public:
  ReaderLease(Database& db, std::unique_ptr<Connection> c) : db_(db), c_(std::move(c)) {}
  ~ReaderLease();
  ReaderLease(ReaderLease&&) = default;
  Connection& operator*() { return *c_; }

 private:
  Database& db_;
  std::unique_ptr<Connection> c_;
};

template <class F>
auto Database::write(F&& fn) -> decltype(fn(std::declval<Connection&>())) {
  std::lock_guard lock(write_mu_);
  begin_write();
  try {
    if constexpr (std::is_void_v<decltype(fn(*writer_))>) {
      fn(*writer_);
      end_write(true);
    } else {
      auto result = fn(*writer_);
      end_write(true);
      return result;
    }
  } catch (...) {
    end_write(false);
    throw;
  }
}

template <class F>
auto Database::read(F&& fn) -> decltype(fn(std::declval<Connection&>())) {
  auto lease = lease_reader();
  Connection& c = *lease;
  c.exec("BEGIN");
  struct End {
    Connection& c;
    ~End() {
      try {
        c.exec("COMMIT");
      } catch (...) {
      }
    }
  } end{c};
  return fn(c);
}

// Applies migrations to `conn` up to `target` (latest when nullopt). Returns the
// resulting version. Exposed for the tests of upgrades.
int migrate(Connection& conn, std::optional<int> target = std::nullopt);

}  // namespace olivia::store
