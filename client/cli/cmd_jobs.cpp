// olivia jobs: list, get, create, cancel, and watch (a live progress bar on stderr
// from the job's server-sent events). Operator role.
#include <unistd.h>

#include <chrono>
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

int run(const std::vector<std::string>& args) {
  if (args.empty()) usage_error("jobs needs a subcommand: list, get, create, cancel, watch");
  const std::string sub = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  return run_remote("jobs " + sub, rest, [&](Args& a, Remote& r) -> int {
    if (sub == "list") {
      client::ListOptions o;
      if (auto s = a.value("--state")) o.filters["state"] = *s;
      if (auto s = a.value("--kind")) o.filters["kind"] = *s;
      if (auto s = a.value("--limit")) o.limit = parse_int(*s, "--limit");
      if (auto s = a.value("--cursor")) o.cursor = *s;
      a.positional();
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
    }
    if (sub == "create") {
      nlohmann::json params = nlohmann::json::object();
      if (auto p = a.value("--params")) {
        try {
          params = nlohmann::json::parse(*p);
        } catch (const nlohmann::json::exception&) {
          usage_error("--params: not JSON: " + *p);
        }
      }
      bool follow = a.flag("--watch");
      auto pos = a.positional();
      if (pos.size() != 1) usage_error("jobs create needs a kind: llu_update, rebuild_bank or train");
      client::Api api(r.config);
      auto job = api.create_job(pos[0], params);
      if (follow) return watch(api, job.id, r.json);
      if (r.json) print_json(job.raw);
      else print_table(kHeader, {row(job)});
      return kExitOk;
    }
    if (sub == "get" || sub == "cancel" || sub == "watch") {
      auto pos = a.positional();
      if (pos.size() != 1) usage_error("jobs " + sub + " needs one job id");
      auto id = parse_id(pos[0], "job id");
      client::Api api(r.config);
      if (sub == "watch") return watch(api, id, r.json);
      auto job = sub == "get" ? api.get_job(id) : api.cancel_job(id);
      if (r.json) print_json(job.raw);
      else print_table(kHeader, {row(job)});
      return kExitOk;
    }
    usage_error("jobs: unknown subcommand '" + sub + "'");
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("jobs", "server jobs: list, get, create, cancel, watch (live progress)",
                   std::string("usage: olivia jobs list [--state S] [--kind K] [--limit N] [--cursor C]\n"
                               "       olivia jobs get ID\n"
                               "       olivia jobs create llu_update|rebuild_bank|train [--params JSON] [--watch]\n"
                               "       olivia jobs cancel ID\n"
                               "       olivia jobs watch ID     progress bar on stderr until the job ends;\n"
                               "                                exit 0 when it succeeded, 1 otherwise\n") +
                       kRemoteFlagsHelp,
                   run);

}  // namespace olivia::cli
