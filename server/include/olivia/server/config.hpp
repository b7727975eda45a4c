// oliviad's configuration: one struct, every option declared once (flag, env var,
// default, help) in server/src/config.cpp's option table. Validate, then apply.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace olivia::server {

enum class LogLevel { kDebug, kInfo, kWarn, kError };

// Which requests get their one-line "request" log entry (--access-log): all of them,
// only errors (status >= 400), or every error and 1 successful request in `every`.
struct AccessLog {
  enum class Mode { kAll, kErrors, kSample };
  Mode mode = Mode::kSample;
  int every = 100;  // kSample: 1 in N successful requests (the 1st, the N+1th, ...)
};

struct ServerConfig {
  // Where and how to listen.
  std::string host = "127.0.0.1";
  int port = 8080;               // 0 = pick a free port (tests)
  int threads = 80;              // HTTP workers: requests being read, computed or answered at once
                                 // (idle keep-alive connections hold none); above plan_queue_depth
                                 // + plan workers, so that waiting plans wait in the plan queue
  int max_connections = 1000;    // open connections in total; past it 503 with Retry-After
  int max_connections_per_client = 256;  // open connections from one client address; past it 503
  // Which Host a request may name (DNS rebinding; server/src/origin_guard.cpp): the
  // loopback names, the listen address, the connection's own address, and these
  // ("name": any port, "name:port": that port). 421 otherwise.
  std::vector<std::string> allowed_hosts;
  bool check_host = false;       // the Host check with tokens too; without tokens it always applies
  // Data and model.
  std::string data_dir = "./var";    // SQLite store, blobs and model versions
  std::string model_dir;             // empty = the active version in the store, else the default
  std::string tokens_file;           // optional file of "role name token" lines
  std::string web_dir;               // the operator console's files; empty = the source tree's web/
  LogLevel log_level = LogLevel::kInfo;
  AccessLog access_log;          // default sample:100 (at 450 plans/s, all: ~9 GB of log a day)
  // Limits (past them: 413 or 400, never a crash).
  std::int64_t max_body_bytes = 16 << 20;
  std::int64_t max_image_pixels = 16'000'000;
  std::int64_t max_lidar_points = 200'000;
  int max_batch = 64;            // images or texts per embed call
  int max_k = 100;               // retrieval top-k
  int max_list_limit = 500;      // ?limit= cap on list routes
  int plan_queue_depth = 64;     // plans admitted at once; past it 429 with Retry-After
  int plan_workers = 0;          // plans computing at once; 0: one per core
  bool plan_pin = true;          // each computing plan on a CPU of its own (its gate slot's)
  bool shield = true;            // the safety shield on plans (a request may turn it off)
  int keep_alive_seconds = 5;    // idle keep-alive connections are closed after this
  int read_timeout_seconds = 10; // one request, headers and body, from its first byte (408 past
                                 // it); also the longest one write of an answer may stall
  int drain_seconds = 0;         // after SIGTERM: answer /readyz 503 this long before stopping
  // Lifelong learning.
  int llu_batch = 50;            // |B|: accepted captions that trigger an llu_update job
  double llu_sample = 1.0;       // share of plan frames kept in the buffer
  double llu_dedup_cosine = 0.98;  // frames closer than this to a buffered one are dropped
  int bank_size = 2000;          // seed captions in D_T
  std::string bank_seed;         // file of seed captions (dataset manifest.jsonl, bank.jsonl or text)
  int llu_steps = 30;            // optimiser steps of one llu_update (Eq. 4 on the batch)
  double llu_lr = 1e-5;          // AdamW learning rate of llu_update
  double llu_probe_drop = 0.05;  // gate: largest allowed drop of probe-set top-1 retrieval
  double llu_anchor = 100;       // weight keeping the batch's and probe's E_I where they were
  int buffer_queue = 256;        // frames waiting to enter the LLU buffer; past it they are dropped
  int job_lease_seconds = 30;    // a running job's lease; renewed at each step
  // Teacher VLM (OpenAI-compatible chat completions); empty URL = operators caption.
  std::string teacher_url;
  std::string teacher_model = "gpt-4o";
  std::string teacher_key_env = "OLIVIA_TEACHER_API_KEY";
  std::string teacher_prompt;    // empty: the built-in prompt (server/src/teacher.cpp)

  bool loopback() const;
  std::string listen() const { return host + ":" + std::to_string(port); }
};

// One declared option.
struct OptionInfo {
  std::string flag;     // "--listen"
  std::string env;      // "OLIVIA_LISTEN"
  std::string metavar;  // "HOST:PORT"
  std::string default_value;
  std::string help;
};
const std::vector<OptionInfo>& option_table();

struct ParseResult {
  ServerConfig config;
  std::vector<std::string> errors;  // every problem, one line each
  bool help = false;
};

// Reads options from the environment first, then argv (argv wins), then validates.
// argv excludes the program name.
ParseResult parse_config(const std::vector<std::string>& args,
                         const std::map<std::string, std::string>& env);
std::map<std::string, std::string> process_environment();

// Every problem with a config, one line each; empty when valid.
std::vector<std::string> validate(const ServerConfig& c);

std::string help_text();  // the option table formatted for --help
const char* log_level_name(LogLevel l);
std::string access_log_name(const AccessLog& a);  // "all", "errors", "sample:N"

}  // namespace olivia::server
