// Raw SQL for the store's own sources (and for tests that read a database file as an
// outside observer): prepared statements, connections with the project's settings and
// the schema migrations. Nothing outside store/ and tests/ includes this header; the
// rest of the project goes through the typed operations and their Reader / Writer.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "olivia/store/database.hpp"

struct sqlite3;
struct sqlite3_stmt;

namespace olivia::store {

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

// Applies migrations to `conn` up to `target` (latest when nullopt). Returns the
// resulting version. Exposed for the tests of upgrades.
int migrate(Connection& conn, std::optional<int> target = std::nullopt);

// float vectors <-> BLOBs (little-endian float32)
std::string floats_to_blob(const std::vector<float>& v);
std::vector<float> blob_to_floats(const std::string& b);

// A JSON column; an empty object when the text does not parse.
nlohmann::json parse_json_or_empty(const std::string& s);

// A state enum's names, one table per enum (in its table's source file): to_string and
// parse go through it, and so does every column and filter of that state.
template <class E, std::size_t N>
using NameTable = std::array<std::pair<E, const char*>, N>;

template <class E, std::size_t N>
const char* name_in(const NameTable<E, N>& t, E v) noexcept {
  for (const auto& [k, name] : t)
    if (k == v) return name;
  return t[0].second;
}

template <class E, std::size_t N>
std::optional<E> parse_in(const NameTable<E, N>& t, std::string_view s) noexcept {
  for (const auto& [k, name] : t)
    if (s == name) return k;
  return std::nullopt;
}

// A state column: a value the code does not know is kCorrupt, not a silent default.
template <class E, std::size_t N>
E state_column(const Statement& st, int i, const NameTable<E, N>& t, const char* column) {
  const std::string s = st.col_text(i);
  if (auto v = parse_in(t, s)) return *v;
  throw StoreError(ErrorKind::kCorrupt, std::string(column) + ": unknown value '" + s + "'");
}

// A filter on a state: its name, or NULL for "any" (binds as `?N IS NULL OR col = ?N`).
template <class E>
std::optional<std::string> name_or_null(const std::optional<E>& v) {
  return v ? std::optional<std::string>(to_string(*v)) : std::nullopt;
}

// The first row of `st` read by `from`, or nullopt when there is none.
template <class From>
auto first_row(Statement& st, From from) -> std::optional<decltype(from(st))> {
  if (!st.step()) return std::nullopt;
  return from(st);
}

// Every row of `st`, each read by `from`.
template <class From>
auto all_rows(Statement& st, From from) -> std::vector<decltype(from(st))> {
  std::vector<decltype(from(st))> out;
  while (st.step()) out.push_back(from(st));
  return out;
}

// A keyset page (`... id > ?n ORDER BY id LIMIT ?m`, m = n + 1): binds the cursor (the
// last id of the previous page, 0 for the first) at n and the limit at n + 1.
inline void bind_page(Statement& st, int n, const Page& p) {
  st.bind(n, p.cursor.value_or(0)).bind(n + 1, p.limit);
}

// The connection under a transaction's Reader or Writer.
inline Connection& sql(Reader& r) {
  return *r.c_;
}

}  // namespace olivia::store
