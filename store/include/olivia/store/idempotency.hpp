// Table `idempotency_keys`: the answers of POSTs sent with an Idempotency-Key, per
// principal. A reservation (status 0) marks a request in progress; a kept answer has
// its HTTP status, content type, headers (a JSON array of [name, value]) and body.
#pragma once

#include <optional>
#include <string>

#include "olivia/store/database.hpp"

namespace olivia::store {

struct IdempotencyRecord {
  std::string fingerprint;
  int status = 0;  // 0: reserved, the first request still running
  std::string content_type, headers_json, body;
  double created_at = 0;  // unix seconds
};

// Drops every key created before `before` (unix seconds).
void expire_idempotency_keys(Writer& w, double before);
std::optional<IdempotencyRecord> find_idempotency_key(Reader& r, const std::string& principal,
                                                      const std::string& key);
// Reserves (or takes over) a key for a request now running, then keeps only the
// newest `keep_per_principal` keys of that principal.
void reserve_idempotency_key(Writer& w, const std::string& principal, const std::string& key,
                             const std::string& fingerprint, double now, int keep_per_principal);
// Drops a reservation whose answer is not kept (a kept answer stays).
void release_idempotency_key(Writer& w, const std::string& principal, const std::string& key);
void record_idempotent_answer(Writer& w, const std::string& principal, const std::string& key,
                              int status, const std::string& content_type,
                              const std::string& headers_json, const std::string& body);
// Drops every reservation (at start-up: no request survives a restart). Returns how many.
int forget_reservations(Writer& w);

}  // namespace olivia::store
