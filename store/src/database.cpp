#include "olivia/store/database.hpp"

#include "sql.hpp"

#include <sqlite3.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include "olivia/store/storage.hpp"

namespace olivia::store {

namespace {
// `errno_of`: the connection whose last OS error explains rc when `db` is not given
// (exec has the message already).
[[noreturn]] void fail(sqlite3* db, int rc, std::string_view what, sqlite3* errno_of = nullptr) {
  const int base = rc & 0xff;
  ErrorKind kind = ErrorKind::kIo;
  if (base == SQLITE_CORRUPT || base == SQLITE_NOTADB) kind = ErrorKind::kCorrupt;
  if (base == SQLITE_CONSTRAINT) kind = ErrorKind::kConflict;
  if (base == SQLITE_BUSY || base == SQLITE_LOCKED) kind = ErrorKind::kUnavailable;
  const std::string detail = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  std::string msg = what == detail ? detail : std::string(what) + ": " + detail;
  // The OS error behind an I/O failure (SQLite keeps the errno of its last system call,
  // except for a short write, which it reports as SQLITE_FULL with errno cleared: the
  // file system had no room, ENOSPC).
  sqlite3* const src = db ? db : errno_of;
  int os = src && (base == SQLITE_IOERR || base == SQLITE_FULL || base == SQLITE_CANTOPEN)
               ? sqlite3_system_errno(src)
               : 0;
  if (base == SQLITE_FULL && os == 0) os = ENOSPC;
  if (os != 0) msg += std::string(" (") + std::strerror(os) + ")";
  if (base == SQLITE_FULL || storage_full_errno(os)) throw StorageFullError(msg, os);
  throw StoreError(kind, msg);
}
}  // namespace

// ---- Statement ----------------------------------------------------------------

Statement::Statement(sqlite3* db, std::string_view sql) : db_(db) {
  int rc = sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr);
  if (rc != SQLITE_OK) fail(db, rc, "prepare");
}
Statement::~Statement() {
  sqlite3_finalize(stmt_);
}
Statement::Statement(Statement&& o) noexcept : db_(o.db_), stmt_(o.stmt_) {
  o.stmt_ = nullptr;
}

Statement& Statement::bind(int i, std::int64_t v) {
  if (int rc = sqlite3_bind_int64(stmt_, i, v); rc != SQLITE_OK) fail(db_, rc, "bind");
  return *this;
}
Statement& Statement::bind(int i, double v) {
  if (int rc = sqlite3_bind_double(stmt_, i, v); rc != SQLITE_OK) fail(db_, rc, "bind");
  return *this;
}
Statement& Statement::bind(int i, std::string_view text) {
  int rc = sqlite3_bind_text64(stmt_, i, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8);
  if (rc != SQLITE_OK) fail(db_, rc, "bind");
  return *this;
}
Statement& Statement::bind_blob(int i, const void* data, std::size_t n) {
  int rc = sqlite3_bind_blob64(stmt_, i, n ? data : "", n, SQLITE_TRANSIENT);
  if (rc != SQLITE_OK) fail(db_, rc, "bind");
  return *this;
}
Statement& Statement::bind_null(int i) {
  if (int rc = sqlite3_bind_null(stmt_, i); rc != SQLITE_OK) fail(db_, rc, "bind");
  return *this;
}

bool Statement::step() {
  int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  fail(db_, rc, "step");
}
void Statement::run() {
  while (step()) {
  }
}
void Statement::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

std::int64_t Statement::col_int(int i) const {
  return sqlite3_column_int64(stmt_, i);
}
double Statement::col_double(int i) const {
  return sqlite3_column_double(stmt_, i);
}
std::string Statement::col_text(int i) const {
  auto* p = sqlite3_column_text(stmt_, i);
  return p ? std::string(reinterpret_cast<const char*>(p), sqlite3_column_bytes(stmt_, i)) : "";
}
std::string Statement::col_blob(int i) const {
  auto* p = sqlite3_column_blob(stmt_, i);
  return p ? std::string(static_cast<const char*>(p), sqlite3_column_bytes(stmt_, i)) : "";
}
bool Statement::col_is_null(int i) const {
  return sqlite3_column_type(stmt_, i) == SQLITE_NULL;
}
std::optional<std::int64_t> Statement::col_opt_int(int i) const {
  if (col_is_null(i)) return std::nullopt;
  return col_int(i);
}
std::optional<std::string> Statement::col_opt_text(int i) const {
  if (col_is_null(i)) return std::nullopt;
  return col_text(i);
}

// ---- Connection ---------------------------------------------------------------

Connection::Connection(const std::filesystem::path& file, bool read_only) {
  const int flags =
      (read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
      SQLITE_OPEN_NOMUTEX;
  int rc = sqlite3_open_v2(file.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = "cannot open database " + file.string() + ": " +
                      (db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc));
    sqlite3_close(db_);
    db_ = nullptr;
    throw StoreError(ErrorKind::kIo, msg);
  }
  sqlite3_extended_result_codes(db_, 1);
  sqlite3_busy_timeout(db_, 5000);
  try {
    exec("PRAGMA foreign_keys = ON");
    if (!read_only) {
      // WAL is persistent in the file; setting it from the writer is enough, but
      // asking again is cheap and makes the setting explicit per connection.
      auto st = prepare("PRAGMA journal_mode = WAL");
      st.step();
      if (st.col_text(0) != "wal") {
        throw StoreError(ErrorKind::kIo, "database " + file.string() + " refused WAL mode");
      }
      exec("PRAGMA synchronous = NORMAL");
    }
  } catch (...) {
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

Connection::~Connection() {
  sqlite3_close(db_);
}

void Connection::exec(std::string_view sql) {
  std::string s(sql);
  char* err = nullptr;
  int rc = sqlite3_exec(db_, s.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    fail(nullptr, rc, msg, db_);
  }
}

std::int64_t Connection::last_insert_rowid() const {
  return sqlite3_last_insert_rowid(db_);
}
int Connection::changes() const {
  return sqlite3_changes(db_);
}
std::int64_t Connection::user_version() {
  auto st = prepare("PRAGMA user_version");
  st.step();
  return st.col_int(0);
}

// ---- migrations ---------------------------------------------------------------

int migrate(Connection& conn, std::optional<int> target) {
  const int latest = latest_schema_version();
  const int want = target.value_or(latest);
  int current = static_cast<int>(conn.user_version());
  if (current > latest) {
    throw StoreError(ErrorKind::kConflict,
                     "database schema version " + std::to_string(current) +
                         " is newer than this binary supports (" + std::to_string(latest) +
                         "); upgrade oliviad, or point --data at another directory");
  }
  for (const auto& m : migrations()) {
    if (m.version <= current || m.version > want) continue;
    conn.exec("BEGIN IMMEDIATE");
    try {
      conn.exec(m.sql);
      conn.exec("PRAGMA user_version = " + std::to_string(m.version));
      conn.exec("COMMIT");
    } catch (const Error& e) {
      conn.exec("ROLLBACK");
      throw StoreError(ErrorKind::kIo, "migration " + std::to_string(m.version) + " (" +
                                           m.description + ") failed: " + e.what());
    }
    current = m.version;
  }
  return current;
}

nlohmann::json parse_json_or_empty(const std::string& s) {
  auto j = nlohmann::json::parse(s, nullptr, false);
  return j.is_discarded() ? nlohmann::json::object() : j;
}

// ---- Database -----------------------------------------------------------------

Database::Database(const std::filesystem::path& file, DatabaseOptions options)
    : file_(file), options_(options) {
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path());
  writer_ = std::make_unique<Connection>(file, false);
  sqlite3_busy_timeout(writer_->raw(), options_.busy_timeout_ms);
  if (options_.quick_check) {
    auto st = writer_->prepare("PRAGMA quick_check");
    std::string report;
    while (st.step()) report += st.col_text(0) + "\n";
    if (report != "ok\n") {
      throw StoreError(ErrorKind::kCorrupt,
                       "database " + file.string() + " failed quick_check: " + report);
    }
  }
  schema_version_ = migrate(*writer_, options_.target_version);
}

Database::~Database() = default;

std::unique_ptr<Connection> Database::take_reader() {
  {
    std::lock_guard lock(readers_mu_);
    if (!idle_readers_.empty()) {
      auto c = std::move(idle_readers_.back());
      idle_readers_.pop_back();
      return c;
    }
  }
  auto c = std::make_unique<Connection>(file_, true);
  sqlite3_busy_timeout(c->raw(), options_.busy_timeout_ms);
  return c;
}

void Database::give_back_reader(std::unique_ptr<Connection> c) {
  std::lock_guard lock(readers_mu_);
  if (static_cast<int>(idle_readers_.size()) < options_.readers)
    idle_readers_.push_back(std::move(c));
}

void Database::run_read(const std::function<void(Reader&)>& body) {
  std::unique_ptr<Connection> c = take_reader();
  c->exec("BEGIN");
  struct End {
    Database& db;
    std::unique_ptr<Connection>& c;
    ~End() {
      try {
        c->exec("COMMIT");
        db.give_back_reader(std::move(c));
      } catch (...) {
        // a connection that cannot end its transaction is dropped, not pooled
      }
    }
  } end{*this, c};
  Reader r(*c);
  body(r);
}

void Database::run_write(const std::function<void(Writer&)>& body) {
  std::lock_guard lock(write_mu_);
  writer_->exec("BEGIN IMMEDIATE");
  try {
    Writer w(*writer_);
    body(w);
    writer_->exec("COMMIT");
  } catch (...) {
    if (!sqlite3_get_autocommit(writer_->raw())) {
      try {
        writer_->exec("ROLLBACK");
      } catch (...) {
      }
    }
    throw;
  }
}

std::string Database::integrity_check() {
  std::lock_guard lock(write_mu_);
  auto st = writer_->prepare("PRAGMA integrity_check");
  std::string report;
  while (st.step()) {
    if (!report.empty()) report.push_back('\n');
    report.append(st.col_text(0));
  }
  return report;
}

}  // namespace olivia::store
