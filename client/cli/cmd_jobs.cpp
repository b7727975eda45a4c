// olivia jobs: list, get, create, cancel, and watch (a live progress bar on stderr
// from the job's server-sent events). Operator role.
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <cstdio>
#include <thread>
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

std::vector<std::string> row(const client::Job& j) {
  return {std::to_string(j.id), j.kind, j.state, fixed(j.progress * 100, 0) + "%", std::to_string(j.step),
          j.loss ? fixed(*j.loss, 4) : "-", j.created_at, shorten(j.error.value_or(""), 40)};
}
const std::vector<std::string> kHeader = {"ID", "KIND", "STATE", "PROGRESS", "STEP", "LOSS", "CREATED", "ERROR"};

int exit_for(const client::Job& j) { return j.state == "succeeded" ? kExitOk : kExitFailure; }

// Follows the job until it ends; the bar goes to stderr (redrawn in place on a
// terminal, one line per update otherwise); --json prints each event as a line.
int watch(client::Api& api, std::int64_t id, bool json) {
  const bool tty = isatty(STDERR_FILENO);
  auto job = api.get_job(id);
  std::string last_line;
  auto draw = [&](const client::Job& j) {
    std::string line = progress_bar(j.progress, 30) + "  " + j.kind + " #" + std::to_string(j.id) + "  " + j.state +
                       "  step " + std::to_string(j.step) + (j.loss ? "  loss " + fixed(*j.loss, 4) : "");
    if (line == last_line) return;
    last_line = line;
    if (tty) std::fprintf(stderr, "\r\033[K%s", line.c_str());
    else std::fprintf(stderr, "%s\n", line.c_str());
    std::fflush(stderr);
  };
  draw(job);
  // The server may end a stream before the job ends (a time limit, a restart): reconnect.
  for (int reconnect = 0; !job.finished(); ++reconnect) {
    if (reconnect > 0) std::this_thread::sleep_for(std::chrono::seconds(1));
    job = api.watch_job(id, [&](const client::JobEvent& e) {
      if (json) std::cout << nlohmann::json{{"event", e.event}, {"data", e.data}}.dump() << std::endl;
      if (e.job) {
        auto j = *e.job;
        if (j.id == 0) j.id = id;
        if (j.kind.empty()) j.kind = job.kind;
        if (j.state.empty()) j.state = job.state;
        job = j;
        draw(j);
        if (j.finished()) return false;
      }
      return true;
    });
    draw(job);
  }
  if (tty) std::fprintf(stderr, "\n");
  if (json) print_json(job.raw);
  else std::cout << "job " << job.id << " " << job.state << (job.error ? ": " + *job.error : "") << '\n';
  return exit_for(job);
}

struct JobsArgs {
  bool json = false, watch = false;
  std::string state, kind, cursor, params;
  int limit = 0;  // 0: the server's default
  std::int64_t id = 0;
};

int list(const JobsArgs& a) {
  return run_remote("jobs list", a.json, [&](Remote& r) -> int {
    client::ListOptions o;
    if (!a.state.empty()) o.filters["state"] = a.state;
    if (!a.kind.empty()) o.filters["kind"] = a.kind;
    if (a.limit > 0) o.limit = a.limit;
    o.cursor = a.cursor;
    client::Api api(r.config);
    auto page = api.list_jobs(o);
    if (r.json) {
      print_json(page.raw);
      return kExitOk;
    }
    std::vector<std::vector<std::string>> rows;
    for (const auto& j : page.items) rows.push_back(row(j));
    print_table(kHeader, rows);
    if (!page.next_cursor.empty()) std::cout << "more: --cursor " << page.next_cursor << '\n';
    return kExitOk;
  });
}

int create(const JobsArgs& a) {
  nlohmann::json params = nlohmann::json::object();
  if (!a.params.empty()) {
    try {
      params = nlohmann::json::parse(a.params);
    } catch (const nlohmann::json::exception&) {
      usage_error("--params: not JSON: " + a.params);
    }
  }
  return run_remote("jobs create", a.json, [&](Remote& r) -> int {
    client::Api api(r.config);
    auto job = api.create_job(a.kind, params);
    if (a.watch) return watch(api, job.id, r.json);
    if (r.json) print_json(job.raw);
    else print_table(kHeader, {row(job)});
    return kExitOk;
  });
}

int one(const std::string& sub, const JobsArgs& a) {
  return run_remote("jobs " + sub, a.json, [&](Remote& r) -> int {
    client::Api api(r.config);
    if (sub == "watch") return watch(api, a.id, r.json);
    auto job = sub == "get" ? api.get_job(a.id) : api.cancel_job(a.id);
    if (r.json) print_json(job.raw);
    else print_table(kHeader, {row(job)});
    return kExitOk;
  });
}

void setup(CLI::App& root) {
  auto a = std::make_shared<JobsArgs>();
  CLI::App* jobs = root.add_subcommand("jobs", "server jobs: list, get, create, cancel, watch (live progress)");
  jobs->require_subcommand(1);
  jobs->footer(kRemoteFooter);  // inherited by the subcommands below

  CLI::App* ls = jobs->add_subcommand("list", "list jobs, newest first");
  ls->add_option("--state", a->state, "only jobs in this state")
      ->check(CLI::IsMember({"queued", "running", "succeeded", "failed", "cancelled"}))
      ->type_name("S");
  ls->add_option("--kind", a->kind, "only jobs of this kind")->type_name("K");
  ls->add_option("--limit", a->limit, "jobs per page (default: the server's)")
      ->check(CLI::Range(1, 100000))
      ->default_str("")
      ->type_name("N");
  ls->add_option("--cursor", a->cursor, "the page after this cursor (printed as 'more: --cursor C')")
      ->type_name("C");
  add_json_flag(ls, a->json);
  on_run(ls, [a] { return list(*a); });

  CLI::App* mk = jobs->add_subcommand("create", "start a job: llu_update, rebuild_bank or train");
  mk->add_option("KIND", a->kind, "llu_update, rebuild_bank or train")->required();
  mk->add_option("--params", a->params, "the job's parameters as a JSON object")->type_name("JSON");
  mk->add_flag("--watch", a->watch, "follow the job with a progress bar until it ends (exit 0 when it succeeded)");
  add_json_flag(mk, a->json);
  on_run(mk, [a] { return create(*a); });

  for (const auto& [name, what] : std::vector<std::pair<std::string, std::string>>{
           {"get", "show one job"},
           {"cancel", "cancel a job"},
           {"watch", "progress bar on stderr until the job ends; exit 0 when it succeeded, 1 otherwise"}}) {
    CLI::App* sub = jobs->add_subcommand(name, what);
    add_id(sub, a->id, "job id");
    add_json_flag(sub, a->json);
    on_run(sub, [a, name = name] { return one(name, *a); });
  }
}

}  // namespace

OLIVIA_CLI_COMMAND("jobs", setup);

}  // namespace olivia::cli
