#include "olivia/server/config.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <functional>
#include <sstream>

#include "olivia/server/origin_guard.hpp"

extern char** environ;

namespace olivia::server {

namespace {

// Parses a whole string as a number; returns an error message or "".
template <class T>
std::string parse_number(const std::string& s, T& out, T lo, T hi) {
  T v{};
  const char* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, v);
  if (ec != std::errc() || p != end) return "'" + s + "' is not a number";
  if (v < lo || v > hi) {
    std::ostringstream os;
    os << s << " is out of range [" << lo << ", " << hi << "]";
    return os.str();
  }
  out = v;
  return "";
}

struct Option {
  OptionInfo info;
  std::function<std::string(ServerConfig&, const std::string&)> set;  // "" or an error
  std::function<std::string(const ServerConfig&)> get;
};

template <class T>
Option number(std::string flag, std::string env, std::string help, T ServerConfig::*field, T lo,
              T hi) {
  return {{flag, env, "N", "", help},
          [=](ServerConfig& c, const std::string& v) { return parse_number(v, c.*field, lo, hi); },
          [=](const ServerConfig& c) {
            std::ostringstream os;
            os << c.*field;
            return os.str();
          }};
}

// A switch: on|off (also 1|0, true|false).
Option on_off(std::string flag, std::string env, std::string help, bool ServerConfig::*field) {
  return {{flag, env, "on|off", "", help},
          [=](ServerConfig& c, const std::string& v) -> std::string {
            if (v == "on" || v == "1" || v == "true") c.*field = true;
            else if (v == "off" || v == "0" || v == "false") c.*field = false;
            else return "'" + v + "' is not on or off";
            return "";
          },
          [=](const ServerConfig& c) { return std::string(c.*field ? "on" : "off"); }};
}

Option text(std::string flag, std::string env, std::string metavar, std::string help,
            std::string ServerConfig::*field) {
  return {{flag, env, metavar, "", help},
          [=](ServerConfig& c, const std::string& v) {
            c.*field = v;
            return std::string();
          },
          [=](const ServerConfig& c) { return c.*field; }};
}

const std::vector<Option>& options() {
  static const std::vector<Option> table = [] {
    std::vector<Option> t;
    t.push_back({{"--listen", "OLIVIA_LISTEN", "HOST:PORT", "", "address to serve on"},
                 [](ServerConfig& c, const std::string& v) -> std::string {
                   auto colon = v.rfind(':');
                   if (colon == std::string::npos || colon == 0) {
                     return "'" + v + "' is not HOST:PORT";
                   }
                   c.host = v.substr(0, colon);
                   if (c.host.size() > 2 && c.host.front() == '[' && c.host.back() == ']') {
                     c.host = c.host.substr(1, c.host.size() - 2);
                   }
                   return parse_number(v.substr(colon + 1), c.port, 0, 65535);
                 },
                 [](const ServerConfig& c) { return c.listen(); }});
    t.push_back({{"--allowed-host", "OLIVIA_ALLOWED_HOSTS", "NAME", "",
                  "a name the Host header may carry besides 127.0.0.1, localhost, [::1], the --listen "
                  "address and the connection's own address: NAME (any port) or NAME:PORT; repeatable, "
                  "comma-separated in the environment (DNS rebinding: other names get 421)"},
                 [](ServerConfig& c, const std::string& v) -> std::string {
                   std::string bad;
                   for (std::size_t pos = 0; pos <= v.size();) {
                     const auto comma = std::min(v.find(',', pos), v.size());
                     auto name = v.substr(pos, comma - pos);
                     name.erase(0, std::min(name.find_first_not_of(" \t"), name.size()));
                     name.erase(name.find_last_not_of(" \t") + 1);
                     if (parse_host_port(name)) {
                       c.allowed_hosts.push_back(name);
                     } else if (!name.empty()) {
                       bad += (bad.empty() ? "'" : ", '") + name + "'";
                     }
                     pos = comma + 1;
                   }
                   return bad.empty() ? "" : bad + " is not NAME or NAME:PORT";
                 },
                 [](const ServerConfig& c) {
                   std::string out;
                   for (const auto& h : c.allowed_hosts) out += (out.empty() ? "" : ",") + h;
                   return out;
                 }});
    t.push_back(on_off("--check-host", "OLIVIA_CHECK_HOST",
                       "with tokens, refuse (421) a Host that is not the listen address or an --allowed-host, as "
                       "a daemon without tokens always does; off suits a proxy that rewrites Host",
                       &ServerConfig::check_host));
    t.push_back(text("--data", "OLIVIA_DATA", "DIR",
                     "data directory: SQLite store, image blobs, model versions", &ServerConfig::data_dir));
    t.push_back(text("--model", "OLIVIA_MODEL", "DIR",
                     "model version directory to serve (default: the store's active version, "
                     "else the bundled default model)",
                     &ServerConfig::model_dir));
    t.push_back(text("--tokens", "OLIVIA_TOKENS", "FILE",
                     "API tokens file, one 'role name token' a line (roles: robot, operator, "
                     "admin); required when not bound to loopback unless tokens exist in the store",
                     &ServerConfig::tokens_file));
    t.push_back({{"--web-dir", "OLIVIA_WEB_DIR", "DIR", "", "the operator console's files, served at / and /web/"},
                 [](ServerConfig& c, const std::string& v) { c.web_dir = v; return std::string(); },
                 [](const ServerConfig& c) { return c.web_dir.empty() ? std::string(OLIVIA_WEB_DIR) : c.web_dir; }});
    t.push_back(number("--threads", "OLIVIA_THREADS",
                       "HTTP worker threads: requests being read, computed or answered at once (an idle "
                       "keep-alive connection holds none); keep it above --plan-queue plus the plan workers",
                       &ServerConfig::threads, 1, 1024));
    t.push_back(number("--max-connections", "OLIVIA_MAX_CONNECTIONS",
                       "open connections in total; past it a new connection is answered 503 with Retry-After",
                       &ServerConfig::max_connections, 1, 1'000'000));
    t.push_back(number("--max-connections-per-client", "OLIVIA_MAX_CONNECTIONS_PER_CLIENT",
                       "open connections from one client address (a proxy in front counts as one client); "
                       "past it 503 with Retry-After",
                       &ServerConfig::max_connections_per_client, 1, 1'000'000));
    t.push_back({{"--log-level", "OLIVIA_LOG_LEVEL", "LEVEL", "", "debug, info, warn or error"},
                 [](ServerConfig& c, const std::string& v) -> std::string {
                   if (v == "debug") c.log_level = LogLevel::kDebug;
                   else if (v == "info") c.log_level = LogLevel::kInfo;
                   else if (v == "warn") c.log_level = LogLevel::kWarn;
                   else if (v == "error") c.log_level = LogLevel::kError;
                   else return "'" + v + "' is not one of debug, info, warn, error";
                   return "";
                 },
                 [](const ServerConfig& c) { return std::string(log_level_name(c.log_level)); }});
    t.push_back({{"--access-log", "OLIVIA_ACCESS_LOG", "all|errors|sample:N", "",
                  "which requests get a \"request\" log line: all, errors (status >= 400) or sample:N (every "
                  "error and 1 in N successful requests; its line carries \"sample\": N)"},
                 [](ServerConfig& c, const std::string& v) -> std::string {
                   if (v == "all") {
                     c.access_log = {AccessLog::Mode::kAll, 1};
                   } else if (v == "errors") {
                     c.access_log = {AccessLog::Mode::kErrors, 1};
                   } else if (v.rfind("sample:", 0) == 0) {
                     int n = 0;
                     if (auto err = parse_number(v.substr(7), n, 1, 1'000'000'000); !err.empty()) {
                       return "sample:N: " + err;
                     }
                     c.access_log = {AccessLog::Mode::kSample, n};
                   } else {
                     return "'" + v + "' is not all, errors or sample:N";
                   }
                   return "";
                 },
                 [](const ServerConfig& c) { return access_log_name(c.access_log); }});
    t.push_back(number<std::int64_t>("--max-body-bytes", "OLIVIA_MAX_BODY_BYTES",
                                     "largest request body accepted (413 past it)",
                                     &ServerConfig::max_body_bytes, 1024, std::int64_t(1) << 32));
    t.push_back(number<std::int64_t>("--max-image-pixels", "OLIVIA_MAX_IMAGE_PIXELS",
                                     "largest image (width x height) decoded",
                                     &ServerConfig::max_image_pixels, 1024, 1'000'000'000));
    t.push_back(number<std::int64_t>("--max-lidar-points", "OLIVIA_MAX_LIDAR_POINTS",
                                     "most LiDAR points in one request",
                                     &ServerConfig::max_lidar_points, 1, 100'000'000));
    t.push_back(number("--max-batch", "OLIVIA_MAX_BATCH", "most images or texts in one embed call",
                       &ServerConfig::max_batch, 1, 4096));
    t.push_back(number("--max-k", "OLIVIA_MAX_K", "largest k for retrieval", &ServerConfig::max_k, 1, 10000));
    t.push_back(number("--max-list-limit", "OLIVIA_MAX_LIST_LIMIT", "cap on ?limit= for lists",
                       &ServerConfig::max_list_limit, 1, 100000));
    t.push_back(number("--plan-queue", "OLIVIA_PLAN_QUEUE",
                       "plan requests admitted at once; past it 429 with Retry-After",
                       &ServerConfig::plan_queue_depth, 1, 100000));
    t.push_back(number("--plan-workers", "OLIVIA_PLAN_WORKERS",
                       "plans computing at once (the rest wait in the queue, first come first served); 0: one per core",
                       &ServerConfig::plan_workers, 0, 1024));
    t.push_back(on_off("--plan-pin", "OLIVIA_PLAN_PIN",
                       "pin each computing plan to a CPU of its own (slot i of --plan-workers to the i-th CPU the "
                       "daemon may use; not when there are more workers than CPUs); off on a host whose cores "
                       "other work shares",
                       &ServerConfig::plan_pin));
    t.push_back(on_off("--shield", "OLIVIA_SHIELD",
                       "the safety shield: a selected trajectory that passes within the robot's radius of a LiDAR "
                       "point is replaced by the best-scored safe one, or the command is a stop (a request's "
                       "\"shield\": false turns it off for that plan)",
                       &ServerConfig::shield));
    t.push_back(number("--keep-alive", "OLIVIA_KEEP_ALIVE",
                       "seconds an idle keep-alive connection stays open (it holds no worker)",
                       &ServerConfig::keep_alive_seconds, 0, 3600));
    t.push_back(number("--read-timeout", "OLIVIA_READ_TIMEOUT",
                       "seconds to read one request, headers and body together, from its first byte (408 "
                       "past it); also the longest one write of an answer may stall",
                       &ServerConfig::read_timeout_seconds, 1, 3600));
    t.push_back(number("--drain", "OLIVIA_DRAIN",
                       "seconds to answer /readyz 503 after SIGTERM before stopping",
                       &ServerConfig::drain_seconds, 0, 600));
    t.push_back(number("--llu-batch", "OLIVIA_LLU_BATCH",
                       "|B|: accepted captions that trigger an llu_update job",
                       &ServerConfig::llu_batch, 1, 100000));
    t.push_back(number("--llu-sample", "OLIVIA_LLU_SAMPLE",
                       "share of plan frames kept in the LLU buffer (0..1)",
                       &ServerConfig::llu_sample, 0.0, 1.0));
    t.push_back(number("--llu-dedup", "OLIVIA_LLU_DEDUP",
                       "embedding cosine above which a frame is a near-duplicate",
                       &ServerConfig::llu_dedup_cosine, -1.0, 1.0));
    t.push_back(number("--bank-size", "OLIVIA_BANK_SIZE", "seed captions in the text bank D_T",
                       &ServerConfig::bank_size, 0, 10'000'000));
    t.push_back(text("--bank-seed", "OLIVIA_BANK_SEED", "FILE",
                     "seed captions of D_T: a dataset manifest.jsonl (train split), a bank.jsonl or one "
                     "caption a line (default: the model version's bank.jsonl)",
                     &ServerConfig::bank_seed));
    t.push_back(number("--llu-steps", "OLIVIA_LLU_STEPS", "optimiser steps of one llu_update job",
                       &ServerConfig::llu_steps, 1, 100000));
    t.push_back(number("--llu-lr", "OLIVIA_LLU_LR", "AdamW learning rate of llu_update",
                       &ServerConfig::llu_lr, 0.0, 1.0));
    t.push_back(number("--llu-probe-drop", "OLIVIA_LLU_PROBE_DROP",
                       "llu_update gate: largest allowed drop of the probe set's top-1 retrieval (0..1)",
                       &ServerConfig::llu_probe_drop, 0.0, 1.0));
    t.push_back(number("--llu-anchor", "OLIVIA_LLU_ANCHOR",
                       "llu_update: weight of the term keeping the E_I of the batch and probe frames where "
                       "they were (the frozen TPN reads E_I); 0: none",
                       &ServerConfig::llu_anchor, 0.0, 1e6));
    t.push_back(number("--buffer-queue", "OLIVIA_BUFFER_QUEUE",
                       "plan frames waiting to enter the LLU buffer; past it they are dropped",
                       &ServerConfig::buffer_queue, 1, 100000));
    t.push_back(number("--job-lease", "OLIVIA_JOB_LEASE", "seconds of a running job's lease (renewed each step)",
                       &ServerConfig::job_lease_seconds, 2, 3600));
    t.push_back(text("--teacher-url", "OLIVIA_TEACHER_URL", "URL",
                     "OpenAI-compatible chat-completions endpoint of the teacher VLM",
                     &ServerConfig::teacher_url));
    t.push_back(text("--teacher-model", "OLIVIA_TEACHER_MODEL", "NAME", "teacher model name",
                     &ServerConfig::teacher_model));
    t.push_back(text("--teacher-key-env", "OLIVIA_TEACHER_KEY_ENV", "VAR",
                     "environment variable holding the teacher's API key",
                     &ServerConfig::teacher_key_env));
    t.push_back(text("--teacher-prompt", "OLIVIA_TEACHER_PROMPT", "TEXT",
                     "system prompt for the teacher (default: built in; asks for {\"long\", \"short\"} JSON)",
                     &ServerConfig::teacher_prompt));
    const ServerConfig defaults;
    for (auto& o : t) o.info.default_value = o.get(defaults);
    return t;
  }();
  return table;
}

}  // namespace

const char* log_level_name(LogLevel l) {
  switch (l) {
    case LogLevel::kDebug: return "debug";
    case LogLevel::kInfo: return "info";
    case LogLevel::kWarn: return "warn";
    case LogLevel::kError: return "error";
  }
  return "info";
}

std::string access_log_name(const AccessLog& a) {
  switch (a.mode) {
    case AccessLog::Mode::kAll: return "all";
    case AccessLog::Mode::kErrors: return "errors";
    case AccessLog::Mode::kSample: return "sample:" + std::to_string(a.every);
  }
  return "all";
}

bool ServerConfig::loopback() const {
  return host == "127.0.0.1" || host == "localhost" || host == "::1" ||
         host.rfind("127.", 0) == 0;
}

const std::vector<OptionInfo>& option_table() {
  static const std::vector<OptionInfo> infos = [] {
    std::vector<OptionInfo> v;
    for (const auto& o : options()) v.push_back(o.info);
    return v;
  }();
  return infos;
}

std::map<std::string, std::string> process_environment() {
  std::map<std::string, std::string> env;
  for (char** e = environ; e && *e; ++e) {
    std::string kv(*e);
    auto eq = kv.find('=');
    if (eq != std::string::npos && kv.rfind("OLIVIA_", 0) == 0) env[kv.substr(0, eq)] = kv.substr(eq + 1);
  }
  return env;
}

ParseResult parse_config(const std::vector<std::string>& args,
                         const std::map<std::string, std::string>& env) {
  ParseResult r;
  for (const auto& o : options()) {
    auto it = env.find(o.info.env);
    if (it == env.end()) continue;
    if (auto err = o.set(r.config, it->second); !err.empty()) {
      r.errors.push_back(o.info.env + ": " + err);
    }
  }
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string arg = args[i];
    if (arg == "--help" || arg == "-h") {
      r.help = true;
      continue;
    }
    std::string value;
    bool has_value = false;
    if (auto eq = arg.find('='); arg.rfind("--", 0) == 0 && eq != std::string::npos) {
      value = arg.substr(eq + 1);
      arg = arg.substr(0, eq);
      has_value = true;
    }
    const Option* opt = nullptr;
    for (const auto& o : options()) {
      if (o.info.flag == arg) opt = &o;
    }
    if (!opt) {
      r.errors.push_back(arg + ": unknown option (see --help)");
      continue;
    }
    if (!has_value) {
      if (i + 1 >= args.size()) {
        r.errors.push_back(arg + ": needs a value (" + opt->info.metavar + ")");
        continue;
      }
      value = args[++i];
    }
    if (auto err = opt->set(r.config, value); !err.empty()) r.errors.push_back(arg + ": " + err);
  }
  if (!r.help) {
    for (auto& e : validate(r.config)) r.errors.push_back(std::move(e));
  }
  return r;
}

std::vector<std::string> validate(const ServerConfig& c) {
  std::vector<std::string> errors;
  if (c.host.empty()) errors.push_back("--listen: empty host");
  if (c.data_dir.empty()) errors.push_back("--data: must not be empty");
  std::error_code ec;
  if (!c.data_dir.empty() && std::filesystem::exists(c.data_dir, ec) &&
      !std::filesystem::is_directory(c.data_dir, ec)) {
    errors.push_back("--data: " + c.data_dir + " exists and is not a directory");
  }
  if (!c.model_dir.empty() && !std::filesystem::is_directory(c.model_dir, ec)) {
    errors.push_back("--model: " + c.model_dir + " is not a directory");
  }
  if (!c.tokens_file.empty() && !std::filesystem::is_regular_file(c.tokens_file, ec)) {
    errors.push_back("--tokens: " + c.tokens_file + " is not a readable file");
  }
  if (!c.bank_seed.empty() && !std::filesystem::is_regular_file(c.bank_seed, ec)) {
    errors.push_back("--bank-seed: " + c.bank_seed + " is not a readable file");
  }
  if (!c.teacher_url.empty() && c.teacher_url.rfind("http://", 0) != 0 &&
      c.teacher_url.rfind("https://", 0) != 0) {
    errors.push_back("--teacher-url: '" + c.teacher_url + "' must start with http:// or https://");
  }
  return errors;
}

std::string help_text() {
  std::ostringstream os;
  os << "usage: oliviad [options]\n"
        "       oliviad token create --role robot|operator|admin --name NAME [--data DIR]\n"
        "       oliviad token list [--data DIR]\n"
        "       oliviad token revoke --name NAME [--data DIR]\n\n"
        "The OLiVia-Nav planning daemon: REST API v1 (see GET /v1/openapi.json).\n"
        "Every option can also be set by its environment variable; flags win.\n\n"
        "options:\n";
  for (const auto& o : option_table()) {
    std::string lhs = o.flag + " " + o.metavar;
    os << "  " << lhs;
    if (lhs.size() >= 26) os << "\n" << std::string(28, ' ');  // a long flag: its help on the next line
    for (std::size_t i = lhs.size(); i < 26; ++i) os << ' ';
    os << o.help << "\n";
    os << "                            [env " << o.env << "; default "
       << (o.default_value.empty() ? "none" : o.default_value) << "]\n";
  }
  os << "  --version                 the version and the git commit it was built from\n";
  os << "  --help                    this text\n";
  return os.str();
}

}  // namespace olivia::server
