// olivia::store: the SQLite store. Every connection runs in WAL mode with
// busy_timeout and foreign keys on; writes run in BEGIN IMMEDIATE transactions;
// the schema is migrated by PRAGMA user_version, one transaction per step.
//
// SQL is private to store/: a transaction hands its body a Reader (db.read) or a
// Writer (db.write), and only the typed operations of the per-table headers
// (images.hpp, captions.hpp, jobs.hpp, models.hpp, bank.hpp, audit.hpp, tokens.hpp,
// idempotency.hpp) accept them. Reading operations take a Reader&, writing ones a
// Writer& (a Writer is a Reader), so a write inside db.read() does not compile.
// Statements and connections live in store/src/sql.hpp, which only the store's own
// sources and the tests (reading a database file as an outside observer) include.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "olivia/base/error.hpp"

namespace olivia::store {

class StoreError : public Error {
 public:
  using Error::Error;
};

class Connection;
class Database;

// Lists are ordered by id; cursor = the last id of the previous page.
struct Page {
  int limit = 100;
  std::optional<std::int64_t> cursor;
};

// A read transaction (one snapshot). Passed by db.read() to its body; valid only there.
class Reader {
 public:
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

 protected:
  explicit Reader(Connection& c) : c_(&c) {}
  ~Reader() = default;

 private:
  friend class Database;
  friend Connection& sql(Reader& r);  // store/src/sql.hpp
  Connection* c_;
};

// A write transaction (BEGIN IMMEDIATE ... COMMIT). Passed by db.write() to its body.
class Writer : public Reader {
 private:
  friend class Database;
  using Reader::Reader;
};

struct DatabaseOptions {
  int busy_timeout_ms = 5000;
  int readers = 4;                    // pooled read-only connections
  bool quick_check = true;            // PRAGMA quick_check at open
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

  // Runs fn(Writer&) inside BEGIN IMMEDIATE ... COMMIT; rolls back if fn throws.
  template <class F>
  auto write(F&& fn) -> std::invoke_result_t<F&, Writer&>;
  // Runs fn(Reader&) on a read-only connection inside a read transaction (one snapshot).
  template <class F>
  auto read(F&& fn) -> std::invoke_result_t<F&, Reader&>;

  int schema_version() const { return schema_version_; }
  const std::filesystem::path& file() const { return file_; }
  std::string integrity_check();  // "ok" or SQLite's report

 private:
  void run_write(const std::function<void(Writer&)>& body);
  void run_read(const std::function<void(Reader&)>& body);
  std::unique_ptr<Connection> take_reader();
  void give_back_reader(std::unique_ptr<Connection> c);

  std::filesystem::path file_;
  DatabaseOptions options_;
  int schema_version_ = 0;
  std::mutex write_mu_;
  std::unique_ptr<Connection> writer_;
  std::mutex readers_mu_;
  std::vector<std::unique_ptr<Connection>> idle_readers_;
};

template <class F>
auto Database::write(F&& fn) -> std::invoke_result_t<F&, Writer&> {
  using R = std::invoke_result_t<F&, Writer&>;
  if constexpr (std::is_void_v<R>) {
    run_write([&](Writer& w) { fn(w); });
  } else {
    std::optional<R> out;
    run_write([&](Writer& w) { out.emplace(fn(w)); });
    return std::move(*out);
  }
}

template <class F>
auto Database::read(F&& fn) -> std::invoke_result_t<F&, Reader&> {
  using R = std::invoke_result_t<F&, Reader&>;
  if constexpr (std::is_void_v<R>) {
    run_read([&](Reader& r) { fn(r); });
  } else {
    std::optional<R> out;
    run_read([&](Reader& r) { out.emplace(fn(r)); });
    return std::move(*out);
  }
}

}  // namespace olivia::store
