// Idempotency-Key on the POSTs that create things (issue 17, item 10), so that a client
// may retry them after a lost answer, a 429/503 or a dropped connection without doing
// the work twice.
//
// Honoured on: POST /v1/jobs, /v1/teacher:run, /v1/bank:rebuild, /v1/images,
// /v1/images/{id}/captions and /v1/captions:import. Ignored elsewhere: plans, retrieval
// and embeddings create nothing a retry could duplicate (the frame buffer dedups by
// sha256), a cancel or an activation is idempotent by itself, and POST /v1/tokens answers
// the new token's secret, which the daemon never stores (its unique name already refuses
// a second token with 409).
//
// The key: 1 to 255 printable ASCII characters (0x20-0x7e), else 400. Keys belong to
// the caller (the token's name; "local" without tokens): two callers never see each
// other's answers. The first request with a key reserves it in the store
// (idempotency_keys, SQLite: it survives a restart) and runs; a 2xx answer (status,
// content type, headers, body up to 1 MiB) is recorded. Within 24 h the same key with
// the same request (method, path, query, content type, body; a multipart body by its
// parts, not its random boundary) gets that answer again, marked
// "Idempotent-Replayed: true", and nothing is done again. Any other answer (an error, an
// answer over 1 MiB) releases the key, so the retry runs. The same key with another
// request: 422 idempotency_key_reused. The same key while the first request still runs:
// 409 idempotency_key_in_progress with Retry-After: 1. Each caller keeps its newest
// 1,000 keys; older ones, and any past 24 h, are forgotten.
#pragma once

#include <functional>

#include "olivia/server/http_types.hpp"
#include "olivia/store/database.hpp"

namespace olivia::server {

struct IdempotencyLimits {
  double window_s = 24 * 3600;           // how long an answer is remembered
  int per_principal = 1000;              // keys kept per caller (the newest)
  std::size_t max_answer_bytes = 1 << 20;  // larger answers are not remembered
};

// Whether a route (by its name) honours the header.
bool honours_idempotency_key(const std::string& route_name);
// "" when `key` is a valid Idempotency-Key, else why not.
std::string idempotency_key_problem(const std::string& key);

// Runs `handler` for `req` under its Idempotency-Key when the route honours one and the
// request carries it; else simply runs it. req.actor must be set (authentication ran).
Response with_idempotency(store::Database& db, const Request& req, const Route& route,
                          const std::function<Response()>& handler, const IdempotencyLimits& limits = {});

// At start-up: forgets the keys whose first request never finished (the process that
// ran it stopped; one daemon per data directory), so that their retries run.
void forget_unfinished_idempotent_requests(store::Database& db);

}  // namespace olivia::server
