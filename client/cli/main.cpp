// olivia: the command-line tool. Local tools (sim, train, eval, embed, bench) and
// remote commands against a running oliviad. Each command is in cmd_<name>.cpp and
// adds itself to the CLI11 application; this file parses the command line and runs
// the action of the (sub)command given.
#include <algorithm>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "command.hpp"
#include "olivia/model/error.hpp"
#include "olivia/version.hpp"
#include "remote.hpp"

namespace olivia::cli {

namespace {

std::vector<std::pair<std::string, CommandSetup>>& commands() {
  static std::vector<std::pair<std::string, CommandSetup>> list;
  return list;
}

std::map<const CLI::App*, Action>& actions() {
  static std::map<const CLI::App*, Action> map;
  return map;
}

std::string& command_line_storage() {
  static std::string line;
  return line;
}

constexpr const char* kExitCodes =
    "exit codes:\n"
    "  0  success\n"
    "  1  the operation failed\n"
    "  2  bad command line\n"
    "  3  server unreachable or not ready\n"
    "  4  the server rejected the request (4xx)\n"
    "\n"
    "olivia <command> --help shows a command's options; olivia --help-all every command's;\n"
    "olivia completion bash prints a bash completion script.";

}  // namespace

bool register_command(const std::string& name, CommandSetup setup) {
  commands().emplace_back(name, std::move(setup));
  return true;
}

void add_commands(CLI::App& root) {
  auto list = commands();
  std::sort(list.begin(), list.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [name, setup] : list) setup(root);
}

void on_run(CLI::App* sub, Action action) { actions()[sub] = std::move(action); }

const Action* action_of(const CLI::App* app) {
  const auto it = actions().find(app);
  return it == actions().end() ? nullptr : &it->second;
}

const CLI::App* selected_leaf(const CLI::App& root) {
  const CLI::App* app = &root;
  for (;;) {
    const auto subs = app->get_subcommands();
    if (subs.empty()) return app;
    app = subs.front();
  }
}

std::string command_path(const CLI::App& root) {
  std::string path;
  for (const CLI::App* app = selected_leaf(root); app && app != &root; app = app->get_parent())
    path = app->get_name() + (path.empty() ? "" : " " + path);
  return path;
}

void set_command_line(int argc, const char* const* argv) {
  std::string line = "olivia";
  for (int i = 1; i < argc; ++i) line += std::string(" ") + argv[i];
  command_line_storage() = line;
}

const std::string& command_line() { return command_line_storage(); }

void usage_error(const std::string& message) { throw Error(ErrorKind::kInvalidArgument, message); }

CLI::Validator existing_file() {
  CLI::Validator v = CLI::ExistingFile;
  return v.description("");
}

CLI::Validator existing_dir() {
  CLI::Validator v = CLI::ExistingDirectory;
  return v.description("");
}

CLI::Validator id_check() {
  return CLI::Validator(
      [](std::string& s) {
        std::int64_t v = 0;
        return CLI::detail::lexical_cast(s, v) && v >= 1 ? std::string{} : "'" + s + "' is not an id (1, 2, ...)";
      },
      "", "ID");
}

CLI::Option* add_id(CLI::App* sub, std::int64_t& id, const std::string& what) {
  return sub->add_option("ID", id, what)->required()->type_name("")->default_str("")->check(id_check());
}

CLI::Validator file_or_stdin() {
  return CLI::Validator(
      [](std::string& path) -> std::string {
        if (path == "-") return {};
        std::error_code ec;
        if (!std::filesystem::is_regular_file(path, ec)) return "File does not exist: " + path;
        return {};
      },
      "FILE|-", "FILE_OR_STDIN");
}

CLI::Validator seed_range_check() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        const auto dots = text.find("..");
        auto number = [](const std::string& s, unsigned long long& v) {
          return !s.empty() && s.find_first_not_of("0123456789") == std::string::npos &&
                 CLI::detail::lexical_cast(s, v);
        };
        unsigned long long a = 0, b = 0;
        const bool ok = dots == std::string::npos
                            ? number(text, a)
                            : number(text.substr(0, dots), a) && number(text.substr(dots + 2), b) && a <= b;
        return ok ? std::string{} : "'" + text + "' is not a seed N or a range A..B with A <= B";
      },
      "A..B", "SEED_RANGE");
}

SeedRange parse_seed_range(const std::string& text) {
  SeedRange r;
  const auto dots = text.find("..");
  // text passed seed_range_check: both numbers convert.
  CLI::detail::lexical_cast(text.substr(0, dots), r.first);
  r.last = r.first;
  if (dots != std::string::npos) CLI::detail::lexical_cast(text.substr(dots + 2), r.last);
  return r;
}

namespace {
std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}
}  // namespace

CLI::Validator at_least(double lo) {
  const std::string b = number_text(lo);
  return CLI::Validator(
      [lo, b](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return "'" + text + "' is not a number";
        return v >= lo ? std::string{} : "Value " + text + " is below " + b;
      },
      lo == 0 ? "NONNEGATIVE" : ">=" + b, "AT_LEAST");
}

CLI::Validator between(double lo, double hi) {
  const std::string range = "[" + number_text(lo) + ", " + number_text(hi) + "]";
  return CLI::Validator(
      [lo, hi, range](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v)) return "'" + text + "' is not a number";
        return v >= lo && v <= hi ? std::string{} : "Value " + text + " is not in " + range;
      },
      "in " + range, "BETWEEN");
}

namespace {

// CLI11's help with the "Usage:" line first (help2man takes it for the man page's
// synopsis) and, for --help-all, every command's full help in turn, not one line each.
class HelpFormatter : public CLI::Formatter {
 public:
  std::string make_help(const CLI::App* app, std::string name, CLI::AppFormatMode mode) const override {
    if (mode == CLI::AppFormatMode::Sub) return make_expanded(app);
    std::string out = one(app, name, true);
    if (mode == CLI::AppFormatMode::All) all(app, name, out);
    return out;
  }

 private:
  // footer_always false: only a footer the parent does not have (--help-all prints the
  // remote commands' footer once per group, not once per subcommand).
  std::string one(const CLI::App* app, const std::string& name, bool footer_always) const {
    std::string out = make_usage(app, name) + "\n" + make_description(app) + make_positionals(app) +
                      make_groups(app, CLI::AppFormatMode::Normal) +
                      make_subcommands(app, CLI::AppFormatMode::Normal);
    const bool own_footer =
        footer_always || !app->get_parent() || app->get_footer() != app->get_parent()->get_footer();
    if (own_footer && !app->get_footer().empty()) out += "\n" + make_footer(app);
    return out;
  }

  void all(const CLI::App* app, const std::string& name, std::string& out) const {
    for (const CLI::App* sub : app->get_subcommands([](const CLI::App* s) { return !s->get_name().empty(); })) {
      const std::string sub_name = name + " " + sub->get_name();
      out += "\n\n" + one(sub, sub_name, false);
      all(sub, sub_name, out);
    }
  }
};

// The help flags are made before an application's option defaults apply: put them in
// the "options" group too, so a command's help has one options section.
void help_flags_in_options_group(CLI::App& app) {
  if (CLI::Option* h = app.get_help_ptr()) h->group("options");
  for (CLI::Option* o : app.get_options())
    if (o->get_group() == "Options") o->group("options");
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) help_flags_in_options_group(*sub);
}

void build_app(CLI::App& app) {
  auto fmt = std::make_shared<HelpFormatter>();
  fmt->label("OPTIONS", "options");
  fmt->label("SUBCOMMAND", "<command>");
  fmt->label("SUBCOMMANDS", "<command>");
  fmt->label("REQUIRED", "(required)");
  fmt->label("Env", "env");
  fmt->label("Positionals", "arguments");
  fmt->column_width(36);
  app.formatter(fmt);
  // Inherited by every subcommand added below: defaults shown in --help, the last of a
  // repeated flag wins, flags a subcommand does not know go to its parent (global flags
  // after the command), and commands are listed as "commands".
  app.option_defaults()
      ->always_capture_default()
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeLast)
      ->group("options");
  app.fallthrough();
  app.group("commands");
  app.set_help_all_flag("--help-all", "Print the help of every command and exit");
  app.set_version_flag(
      "--version", std::string("olivia ") + kVersion + " (commit " + kGitCommit + ")",
      "Print the version and exit");
  app.require_subcommand(1);
  add_global_options(app);
  add_commands(app);
  app.footer(kExitCodes);  // after the commands: a footer is inherited by the ones added later
  help_flags_in_options_group(app);
}

int run_action(const CLI::App& app) {
  const CLI::App* leaf = selected_leaf(app);
  const std::string name = command_path(app);
  const Action* action = action_of(leaf);
  if (!action) {  // a command group without its subcommand; require_subcommand catches it first
    std::cerr << "olivia " << name << ": needs a command (see olivia " << name << " --help)\n";
    return kExitUsage;
  }
  try {
    return (*action)();
  } catch (const Error& e) {
    std::fprintf(stderr, "olivia %s: %s\n", name.c_str(), e.what());
    return e.kind() == ErrorKind::kInvalidArgument ? kExitUsage : kExitFailure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "olivia %s: %s\n", name.c_str(), e.what());
    return kExitFailure;
  }
}

}  // namespace

}  // namespace olivia::cli

int main(int argc, char** argv) {
  using namespace olivia::cli;
  set_command_line(argc, argv);
  std::vector<std::string> args(argv + 1, argv + argc);
  // `olivia help [COMMAND...]` is `olivia [COMMAND...] --help`.
  if (!args.empty() && args.front() == "help") {
    args.erase(args.begin());
    args.push_back("--help");
  }
  CLI::App app("OLiVia-Nav tools: local commands work on files, remote ones talk to an oliviad.", "olivia");
  build_app(app);
  if (args.empty()) {
    std::cout << app.help();
    return kExitUsage;
  }
  std::reverse(args.begin(), args.end());  // CLI11 takes the arguments last first
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);  // --help, --version
    const std::string path = command_path(app);
    const std::string where = path.empty() ? "olivia" : "olivia " + path;
    std::string message = e.what();
    // `olivia frobnicate`: CLI11 says a subcommand is required; say which word it did not know.
    const CLI::App* leaf = selected_leaf(app);
    const auto rest = app.remaining(true);
    const auto subs = leaf->get_subcommands({});
    if (!subs.empty() && e.get_name() == "RequiredError" && leaf->get_subcommands().empty()) {
      if (!rest.empty()) {
        message = "unknown command '" + rest.front() + "'";
      } else {
        message = "needs a command:";
        for (const CLI::App* s : subs) message += " " + s->get_name();
      }
    }
    std::cerr << where << ": " << message << " (see " << where << " --help)\n";
    return kExitUsage;
  }
  return run_action(app);
}
