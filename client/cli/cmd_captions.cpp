// olivia captions: the review queue and JSONL exchange (import, export, list, get,
// review, teacher). Operator role.
#include <termios.h>
#include <unistd.h>

#include <cstdio>
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

client::ListOptions list_options(Args& a) {
  client::ListOptions o;
  if (auto s = a.value("--status")) o.filters["status"] = *s;
  if (auto s = a.value("--source")) o.filters["source"] = *s;
  if (auto s = a.value("--image-id")) o.filters["image_id"] = *s;
  if (auto s = a.value("--limit")) o.limit = parse_int(*s, "--limit");
  if (auto s = a.value("--cursor")) o.cursor = *s;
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

int review(Args& a, Remote& r) {
  auto id = a.value("--id");
  bool accept = a.flag("--accept"), reject = a.flag("--reject");
  auto long_text = a.value("--edit-long"), short_text = a.value("--edit-short");
  auto opt = list_options(a);
  a.positional();
  client::Api api(r.config);
  if (!id) {
    if (accept || reject || long_text || short_text) usage_error("--accept, --reject and --edit-* need --id N");
    return review_interactive(api, opt, r.json);
  }
  if (accept && reject) usage_error("--accept and --reject together");
  if (!accept && !reject && !long_text && !short_text) {
    usage_error("captions review --id N needs --accept, --reject or --edit-long/--edit-short");
  }
  client::CaptionPatch p;
  if (accept) p.status = "accepted";
  if (reject) p.status = "rejected";
  p.long_text = long_text;
  p.short_text = short_text;
  auto c = api.patch_caption(parse_id(*id, "--id"), p);
  if (r.json) print_json(c.raw);
  else print_table(kHeader, {row(c)});
  return kExitOk;
}

int run(const std::vector<std::string>& args) {
  if (args.empty()) usage_error("captions needs a subcommand: import, export, list, get, review, teacher");
  const std::string sub = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  return run_remote("captions " + sub, rest, [&](Args& a, Remote& r) -> int {
    if (sub == "review") return review(a, r);
    if (sub == "import") {
      auto files = a.positional();
      if (files.size() != 1) usage_error("captions import needs one JSONL file ('-' for stdin)");
      client::Api api(r.config);
      auto res = api.import_captions(read_input(files[0]));
      if (r.json) {
        print_json(res.raw);
      } else {
        std::vector<std::vector<std::string>> rows;
        for (const auto& l : res.lines) {
          rows.push_back({std::to_string(l.line), l.status, l.caption_id ? std::to_string(*l.caption_id) : "-",
                          l.error});
        }
        print_table({"LINE", "STATUS", "CAPTION_ID", "ERROR"}, rows);
        std::cout << res.ok << " ok, " << res.failed << " failed\n";
      }
      return res.failed > 0 ? kExitFailure : kExitOk;
    }
    if (sub == "export") {
      std::string output = a.value("--output").value_or("-");
      auto opt = list_options(a);
      a.positional();
      client::Api api(r.config);
      write_output(output, api.export_captions(opt));
      return kExitOk;
    }
    if (sub == "list") {
      auto opt = list_options(a);
      a.positional();
      client::Api api(r.config);
      auto page = api.list_captions(opt);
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
    if (sub == "get") {
      auto pos = a.positional();
      if (pos.size() != 1) usage_error("captions get needs one caption id");
      client::Api api(r.config);
      auto c = api.get_caption(parse_id(pos[0], "caption id"));
      if (r.json) {
        print_json(c.raw);
        return kExitOk;
      }
      show(c);
      for (const auto& v : c.revisions) {
        std::cout << "  revision " << v.revision << " " << v.status << " by " << v.editor << " at " << v.at
                  << ": " << shorten(v.short_text, 60) << '\n';
      }
      return kExitOk;
    }
    if (sub == "teacher") {
      nlohmann::json params = nlohmann::json::object();
      if (auto l = a.value("--limit")) params["limit"] = parse_int(*l, "--limit");
      a.positional();
      client::Api api(r.config);
      auto res = api.run_teacher(params);
      if (r.json) print_json(res);
      else std::cout << res.dump() << '\n';
      return kExitOk;
    }
    usage_error("captions: unknown subcommand '" + sub + "'");
  });
}

}  // namespace

OLIVIA_CLI_COMMAND(
    "captions", "caption review queue: import, export, list, get, review, teacher",
    std::string("usage: olivia captions import FILE.jsonl     one {image_sha256|image_id, long, short, source} a line\n"
                "       olivia captions export [--output F] [--status S] [--source S]\n"
                "       olivia captions list [--status pending|accepted|rejected] [--source S] [--image-id N]\n"
                "                            [--limit N] [--cursor C]\n"
                "       olivia captions get ID                 with its revisions\n"
                "       olivia captions review                 interactive: a accept, e edit (then accept),\n"
                "                                              r reject, s skip, q quit\n"
                "       olivia captions review --id N (--accept | --reject) [--edit-long T] [--edit-short T]\n"
                "       olivia captions teacher [--limit N]    ask the teacher VLM to caption buffered images\n"
                "import exits 1 when any line failed.\n") +
        kRemoteFlagsHelp,
    run);

}  // namespace olivia::cli
