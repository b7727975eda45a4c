#include "olivia/server/token_command.hpp"

#include <cstdio>
#include <filesystem>

#include "olivia/server/auth.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/tokens.hpp"

namespace olivia::server {

int run_token_command(const std::vector<std::string>& args) {
  const char* usage =
      "usage: oliviad token create --role robot|operator|admin --name NAME [--data DIR]\n"
      "       oliviad token list [--data DIR]\n"
      "       oliviad token revoke --name NAME [--data DIR]\n"
      "create prints the token once; only its sha256 is stored.\n";
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    std::fputs(usage, args.empty() ? stderr : stdout);
    return args.empty() ? 2 : 0;
  }
  std::string verb = args[0], role, name, data = "./var";
  for (std::size_t i = 1; i < args.size(); ++i) {
    auto value = [&]() -> std::string {
      if (i + 1 >= args.size()) return "";
      return args[++i];
    };
    if (args[i] == "--role") role = value();
    else if (args[i] == "--name") name = value();
    else if (args[i] == "--data") data = value();
    else {
      std::fprintf(stderr, "oliviad token: unknown option %s\n%s", args[i].c_str(), usage);
      return 2;
    }
  }
  try {
    std::filesystem::create_directories(data);
    store::Database db(std::filesystem::path(data) / "olivia.db");
    if (verb == "create") {
      auto r = role_from_name(role);
      if (!r || name.empty()) {
        std::fprintf(stderr, "oliviad token create: needs --role robot|operator|admin and --name\n");
        return 2;
      }
      std::printf("%s\n", TokenAuth::create(db, *r, name).c_str());
      std::fprintf(stderr,
                   "token '%s' (%s) created; it is shown only once. A running daemon that requires tokens "
                   "accepts it within a second; one started without tokens stays open until it restarts.\n",
                   name.c_str(), role.c_str());
      return 0;
    }
    if (verb == "list") {
      const auto rows = db.read([](store::Reader& c) { return store::list_tokens(c, false); });
      std::printf("%-24s %-9s %-26s %s\n", "NAME", "ROLE", "CREATED", "REVOKED");
      for (const auto& t : rows) {
        std::printf("%-24s %-9s %-26s %s\n", t.name.c_str(), t.role.c_str(), t.created_at.c_str(),
                    t.revoked_at.value_or("").c_str());
      }
      return 0;
    }
    if (verb == "revoke") {
      if (name.empty()) {
        std::fprintf(stderr, "oliviad token revoke: needs --name\n");
        return 2;
      }
      if (!TokenAuth::revoke(db, name)) {
        std::fprintf(stderr, "oliviad token revoke: no active token named '%s'\n", name.c_str());
        return 1;
      }
      std::fprintf(stderr, "token '%s' revoked; a running daemon refuses it within a second.\n", name.c_str());
      return 0;
    }
    std::fprintf(stderr, "oliviad token: unknown verb '%s'\n%s", verb.c_str(), usage);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "oliviad token: %s\n", e.what());
    return 1;
  }
}

}  // namespace olivia::server
