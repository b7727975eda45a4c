// The schema, as an append-only list of migrations. Never edit a released step:
// add a new one. Each runs in one transaction that also sets PRAGMA user_version.
#include "olivia/store/database.hpp"
#include "sql.hpp"

namespace olivia::store {

const std::vector<Migration>& migrations() {
  static const std::vector<Migration> list = {
      {1, "service tables: settings, API tokens, audit log",
       R"sql(
CREATE TABLE settings (
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
CREATE TABLE tokens (
  id          INTEGER PRIMARY KEY,
  name        TEXT NOT NULL UNIQUE,
  role        TEXT NOT NULL CHECK (role IN ('robot', 'operator', 'admin')),
  hash        TEXT NOT NULL UNIQUE,          -- hex sha256 of the token; the token is never stored
  created_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
  revoked_at  TEXT
);
CREATE TABLE audit_log (
  id          INTEGER PRIMARY KEY,
  at          TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
  actor       TEXT NOT NULL,                 -- token name or "local"
  action      TEXT NOT NULL,                 -- "caption.accept", "model.activate", ...
  subject     TEXT NOT NULL,                 -- "caption:12", "model:v0003", ...
  detail      TEXT NOT NULL DEFAULT '{}'     -- JSON
);
)sql"},
      {2, "images (the LLU buffer and uploads) and captions with revisions",
       R"sql(
CREATE TABLE images (
  id          INTEGER PRIMARY KEY,
  sha256      TEXT NOT NULL UNIQUE,
  mime        TEXT NOT NULL,
  width       INTEGER NOT NULL,
  height      INTEGER NOT NULL,
  bytes       INTEGER NOT NULL,
  robot_id    TEXT,
  origin      TEXT NOT NULL CHECK (origin IN ('plan', 'upload', 'import')),
  status      TEXT NOT NULL DEFAULT 'buffered'
              CHECK (status IN ('buffered', 'captioned', 'trained', 'rejected')),
  embedding   BLOB,                          -- float32 E_I at intake, for near-duplicate checks
  created_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX images_status ON images(status, id);
CREATE INDEX images_robot ON images(robot_id, id);
CREATE TABLE captions (
  id          INTEGER PRIMARY KEY,
  image_id    INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
  long_text   TEXT NOT NULL,
  short_text  TEXT NOT NULL,
  source      TEXT NOT NULL,                 -- "teacher:<model>" or "operator:<name>"
  status      TEXT NOT NULL CHECK (status IN ('pending', 'accepted', 'rejected')),
  reviewer    TEXT,
  revision    INTEGER NOT NULL DEFAULT 1,
  created_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
  updated_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX captions_status ON captions(status, id);
CREATE INDEX captions_image ON captions(image_id);
CREATE TABLE caption_revisions (
  caption_id  INTEGER NOT NULL REFERENCES captions(id) ON DELETE CASCADE,
  revision    INTEGER NOT NULL,
  long_text   TEXT NOT NULL,
  short_text  TEXT NOT NULL,
  status      TEXT NOT NULL,
  editor      TEXT NOT NULL,
  at          TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
  PRIMARY KEY (caption_id, revision)
);
)sql"},
      {3, "model versions, jobs with leases, the text bank D_T",
       R"sql(
CREATE TABLE models (
  version     TEXT PRIMARY KEY,              -- "v0001", ...
  dir         TEXT NOT NULL,                 -- relative to the data directory, or absolute
  parent      TEXT REFERENCES models(version),
  card        TEXT NOT NULL DEFAULT '{}',    -- card.json as written
  active      INTEGER NOT NULL DEFAULT 0 CHECK (active IN (0, 1)),
  created_at  TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE UNIQUE INDEX models_one_active ON models(active) WHERE active = 1;
CREATE TABLE jobs (
  id           INTEGER PRIMARY KEY,
  kind         TEXT NOT NULL CHECK (kind IN ('llu_update', 'rebuild_bank', 'train')),
  state        TEXT NOT NULL DEFAULT 'queued'
               CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
  params       TEXT NOT NULL DEFAULT '{}',
  progress     REAL NOT NULL DEFAULT 0,
  step         INTEGER NOT NULL DEFAULT 0,
  loss         REAL,
  metrics      TEXT NOT NULL DEFAULT '{}',
  error        TEXT,
  attempts     INTEGER NOT NULL DEFAULT 0,
  lease_owner  TEXT,
  lease_until  REAL,                         -- unix seconds
  heartbeat_at REAL,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  created_at   TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
  started_at   TEXT,
  finished_at  TEXT
);
CREATE INDEX jobs_state ON jobs(state, id);
CREATE TABLE bank_entries (
  id          INTEGER PRIMARY KEY,
  model_version TEXT NOT NULL,
  caption_id  INTEGER REFERENCES captions(id) ON DELETE CASCADE,  -- NULL for seed captions
  text        TEXT NOT NULL,
  embedding   BLOB NOT NULL                  -- float32 E_T, L2-normalised
);
CREATE INDEX bank_by_model ON bank_entries(model_version, id);
)sql"},
      {4, "teacher_run jobs; remembered answers of requests sent with an Idempotency-Key",
       // SQLite cannot change a CHECK constraint in place: jobs is rebuilt with the new
       // kind (no table refers to it), rows and ids kept.
       R"sql(
CREATE TABLE jobs_v4 (
  id           INTEGER PRIMARY KEY,
  kind         TEXT NOT NULL CHECK (kind IN ('llu_update', 'rebuild_bank', 'train', 'teacher_run')),
  state        TEXT NOT NULL DEFAULT 'queued'
               CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
  params       TEXT NOT NULL DEFAULT '{}',
  progress     REAL NOT NULL DEFAULT 0,
  step         INTEGER NOT NULL DEFAULT 0,
  loss         REAL,
  metrics      TEXT NOT NULL DEFAULT '{}',
  error        TEXT,
  attempts     INTEGER NOT NULL DEFAULT 0,
  lease_owner  TEXT,
  lease_until  REAL,
  heartbeat_at REAL,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  created_at   TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
  started_at   TEXT,
  finished_at  TEXT
);
INSERT INTO jobs_v4 SELECT id, kind, state, params, progress, step, loss, metrics, error, attempts, lease_owner,
  lease_until, heartbeat_at, cancel_requested, created_at, started_at, finished_at FROM jobs;
DROP TABLE jobs;
ALTER TABLE jobs_v4 RENAME TO jobs;
CREATE INDEX jobs_state ON jobs(state, id);
CREATE TABLE idempotency_keys (
  principal    TEXT NOT NULL,                -- the token's name ("local" without tokens)
  key          TEXT NOT NULL,                -- the Idempotency-Key header, printable ASCII
  fingerprint  TEXT NOT NULL,                -- hex sha256 of method, path, query, body
  status       INTEGER NOT NULL DEFAULT 0,   -- 0 while the first request runs
  content_type TEXT NOT NULL DEFAULT '',
  headers      TEXT NOT NULL DEFAULT '[]',   -- JSON [[name, value], ...] of the answer
  body         BLOB NOT NULL DEFAULT x'',
  created_at   REAL NOT NULL,                -- unix seconds
  PRIMARY KEY (principal, key)
);
CREATE INDEX idempotency_by_age ON idempotency_keys(created_at);
CREATE INDEX idempotency_by_principal ON idempotency_keys(principal, created_at);
)sql"},
  };
  return list;
}

int latest_schema_version() {
  return migrations().back().version;
}

}  // namespace olivia::store
