// olivia captions: the review queue and JSONL exchange (import, export, list, get,
// review, teacher). Operator role.
#include <termios.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <memory>
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

struct CaptionsArgs {
  bool json = false, accept = false, reject = false;
  std::string status, source, image_id, cursor, output = "-", file, edit_long, edit_short;
  int limit = 0;
  std::int64_t id = 0;
  int teacher_limit = 0;
};

client::ListOptions list_options(const CaptionsArgs& a) {
  client::ListOptions o;
  if (!a.status.empty()) o.filters["status"] = a.status;
  if (!a.source.empty()) o.filters["source"] = a.source;
  if (!a.image_id.empty()) o.filters["image_id"] = a.image_id;
  if (a.limit > 0) o.limit = a.limit;
  o.cursor = a.cursor;
  return o;
}

std::vector<std::string> row(const client::Caption& c) {
  return {std::to_string(c.id), std::to_string(c.image_id), c.status, c.source, std::to_string(c.revision),
          shorten(c.short_text, 40), shorten(c.long_text, 60)};
}
const std::vector<std::string> kHeader = {"ID", "IMAGE", "STATUS", "SOURCE", "REV", "SHORT", "LONG"};

void show(const client::Caption& c) {
  std::cout << "\ncaption " << c.id << "  image " << c.image_id << "  " << c.status << "  source " << c.source
            << "  revision " << c.revision << '\n'
            << "  long:  " << c.long_text << '\n'
            << "  short: " << c.short_text << '\n';
}

// One key: a single keypress on a terminal, else the first character of a line. 0 at EOF.
char read_key() {
  if (isatty(STDIN_FILENO)) {
    termios old{};
    tcgetattr(STDIN_FILENO, &old);
    termios raw = old;
    raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO);
    raw.c_cc[VMIN] = 1;
    raw.c_cc[VTIME] = 0;
    tcsetattr(STDIN_FILENO, TCSANOW, &raw);
    int ch = std::getchar();
    tcsetattr(STDIN_FILENO, TCSANOW, &old);
    std::cout << (ch == EOF ? '\n' : static_cast<char>(ch)) << '\n';
    return ch == EOF ? 0 : static_cast<char>(ch);
  }
  std::string line;
  if (!std::getline(std::cin, line)) return 0;
  for (char ch : line) {
    if (ch != ' ' && ch != '\t') return ch;
  }
  return '\n';
}

std::string read_text(const std::string& prompt, const std::string& current) {
  std::cout << prompt << " (empty keeps: " << shorten(current, 60) << ")\n> " << std::flush;
  std::string line;
  if (!std::getline(std::cin, line) || line.empty()) return current;
  return line;
}

int review_interactive(client::Api& api, client::ListOptions opt, bool json) {
  if (opt.filters.find("status") == opt.filters.end()) opt.filters["status"] = "pending";
  int accepted = 0, rejected = 0, edited = 0, skipped = 0;
  bool quit = false;
  std::string cursor = opt.cursor;
  do {
    opt.cursor = cursor;
    auto page = api.list_captions(opt);
    if (page.items.empty() && accepted + rejected + edited + skipped == 0) {
      std::cout << "no " << opt.filters["status"] << " captions to review\n";
    }
    for (const auto& c : page.items) {
      show(c);
      for (;;) {
        std::cout << "[a]ccept  [e]dit  [r]eject  [s]kip  [q]uit > " << std::flush;
        char k = read_key();
        if (k == 'a') {
          api.accept_caption(c.id);
          ++accepted;
        } else if (k == 'r') {
          api.reject_caption(c.id);
          ++rejected;
        } else if (k == 'e') {
          client::CaptionPatch p;
          p.long_text = read_text("long caption", c.long_text);
          p.short_text = read_text("short caption", c.short_text);
          p.status = "accepted";
          api.patch_caption(c.id, p);
          ++edited;
        } else if (k == 's' || k == '\n') {
          ++skipped;
        } else if (k == 'q' || k == 0) {
          quit = true;
        } else {
          std::cout << "keys: a accept, e edit then accept, r reject, s skip, q quit\n";
          continue;
        }
        break;
      }
      if (quit) break;
    }
    cursor = page.next_cursor;
  } while (!quit && !cursor.empty());
  if (json) {
    print_json({{"accepted", accepted}, {"edited", edited}, {"rejected", rejected}, {"skipped", skipped}});
  } else {
    std::cout << "reviewed: " << accepted << " accepted, " << edited << " edited, " << rejected << " rejected, "
              << skipped << " skipped\n";
  }
  return kExitOk;
}

int review(const CaptionsArgs& a, Remote& r) {
  client::Api api(r.config);
  const bool edit = !a.edit_long.empty() || !a.edit_short.empty();
  if (a.id == 0) {
    if (a.accept || a.reject || edit) usage_error("--accept, --reject and --edit-* need --id N");
    return review_interactive(api, list_options(a), r.json);
  }
  if (a.accept && a.reject) usage_error("--accept and --reject together");
  if (!a.accept && !a.reject && !edit) {
    usage_error("captions review --id N needs --accept, --reject or --edit-long/--edit-short");
  }
  client::CaptionPatch p;
  if (a.accept) p.status = "accepted";
  if (a.reject) p.status = "rejected";
  if (!a.edit_long.empty()) p.long_text = a.edit_long;
  if (!a.edit_short.empty()) p.short_text = a.edit_short;
  auto c = api.patch_caption(a.id, p);
  if (r.json) print_json(c.raw);
  else print_table(kHeader, {row(c)});
  return kExitOk;
}

int import_file(const CaptionsArgs& a, Remote& r) {
  client::Api api(r.config);
  auto res = api.import_captions(read_input(a.file));
  if (r.json) {
    print_json(res.raw);
  } else {
    std::vector<std::vector<std::string>> rows;
    for (const auto& l : res.lines) {
      rows.push_back({std::to_string(l.line), l.status, l.caption_id ? std::to_string(*l.caption_id) : "-", l.error});
    }
    print_table({"LINE", "STATUS", "CAPTION_ID", "ERROR"}, rows);
    std::cout << res.ok << " ok, " << res.failed << " failed\n";
  }
  return res.failed > 0 ? kExitFailure : kExitOk;
}

int list(const CaptionsArgs& a, Remote& r) {
  client::Api api(r.config);
  auto page = api.list_captions(list_options(a));
  if (r.json) {
    print_json(page.raw);
    return kExitOk;
  }
  std::vector<std::vector<std::string>> rows;
  for (const auto& c : page.items) rows.push_back(row(c));
  print_table(kHeader, rows);
  if (!page.next_cursor.empty()) std::cout << "more: --cursor " << page.next_cursor << '\n';
  return kExitOk;
}

int get(const CaptionsArgs& a, Remote& r) {
  client::Api api(r.config);
  auto c = api.get_caption(a.id);
  if (r.json) {
    print_json(c.raw);
    return kExitOk;
  }
  show(c);
  for (const auto& v : c.revisions) {
    std::cout << "  revision " << v.revision << " " << v.status << " by " << v.editor << " at " << v.at << ": "
              << shorten(v.short_text, 60) << '\n';
  }
  return kExitOk;
}

int teacher(const CaptionsArgs& a, Remote& r) {
  nlohmann::json params = nlohmann::json::object();
  if (a.teacher_limit > 0) params["limit"] = a.teacher_limit;
  client::Api api(r.config);
  auto res = api.run_teacher(params);
  if (r.json) print_json(res);
  else std::cout << res.dump() << '\n';
  return kExitOk;
}

void setup(CLI::App& root) {
  auto a = std::make_shared<CaptionsArgs>();
  CLI::App* captions =
      root.add_subcommand("captions", "caption review queue: import, export, list, get, review, teacher");
  captions->require_subcommand(1);
  captions->footer(kRemoteFooter);
  auto remote = [a](CLI::App* sub, int (*body)(const CaptionsArgs&, Remote&)) {
    add_json_flag(sub, a->json);
    on_run(sub, [a, body, name = "captions " + sub->get_name()] {
      return run_remote(name, a->json, [&](Remote& r) -> int { return body(*a, r); });
    });
  };
  auto filters = [a](CLI::App* sub, bool paging) {
    sub->add_option("--status", a->status, "only captions with this status")
        ->check(CLI::IsMember({"pending", "accepted", "rejected"}))
        ->type_name("S");
    sub->add_option("--source", a->source, "only captions from this source, e.g. teacher:gpt-4o")->type_name("S");
    sub->add_option("--image-id", a->image_id, "only captions of this image")
        ->check(id_check())
        ->type_name("N");
    if (!paging) return;
    sub->add_option("--limit", a->limit, "captions per page (default: the server's)")
        ->check(CLI::Range(1, 100000))
        ->default_str("")
        ->type_name("N");
    sub->add_option("--cursor", a->cursor, "the page after this cursor")->type_name("C");
  };

  CLI::App* imp = captions->add_subcommand(
      "import", "import captions from JSONL, one {image_sha256|image_id, long, short, source} a line; "
                "exits 1 when any line failed");
  imp->add_option("FILE", a->file, "the JSONL file ('-' reads stdin)")->required()->check(file_or_stdin());
  remote(imp, import_file);

  CLI::App* exp = captions->add_subcommand("export", "export captions as JSONL");
  exp->add_option("--output", a->output, "write them to F ('-': stdout)")->type_name("F");
  filters(exp, true);
  on_run(exp, [a] {
    return run_remote("captions export", a->json, [&](Remote& r) -> int {
      client::Api api(r.config);
      write_output(a->output, api.export_captions(list_options(*a)));
      return kExitOk;
    });
  });

  CLI::App* ls = captions->add_subcommand("list", "list captions");
  filters(ls, true);
  remote(ls, list);

  CLI::App* one = captions->add_subcommand("get", "one caption with its revisions");
  add_id(one, a->id, "caption id");
  remote(one, get);

  CLI::App* rev = captions->add_subcommand(
      "review", "review the queue: interactive (a accept, e edit then accept, r reject, s skip, q quit), "
                "or one caption with --id N");
  rev->add_option("--id", a->id, "review this caption, not interactively")
      ->check(id_check())
      ->default_str("")
      ->type_name("N");
  rev->add_flag("--accept", a->accept, "accept caption --id");
  rev->add_flag("--reject", a->reject, "reject caption --id");
  rev->add_option("--edit-long", a->edit_long, "replace the long caption of --id")->type_name("TEXT");
  rev->add_option("--edit-short", a->edit_short, "replace the short caption of --id")->type_name("TEXT");
  filters(rev, true);
  remote(rev, review);

  CLI::App* t = captions->add_subcommand("teacher", "ask the teacher VLM to caption buffered images");
  t->add_option("--limit", a->teacher_limit, "at most N images (default: the server's)")
      ->check(CLI::Range(1, 100000))
      ->default_str("")
      ->type_name("N");
  remote(t, teacher);
}

}  // namespace

OLIVIA_CLI_COMMAND("captions", setup);

}  // namespace olivia::cli
