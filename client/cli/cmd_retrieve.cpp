// olivia retrieve: the k nearest captions of the text bank D_T for an image.
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

int run(const std::vector<std::string>& args) {
  return run_remote("retrieve", args, [](Args& a, Remote& r) {
    auto image = a.value("--image");
    if (!image) usage_error("retrieve needs --image F");
    int k = 5;
    if (auto kv = a.value("--k")) k = parse_int(*kv, "--k");
    a.positional();
    client::Api api(r.config);
    auto res = api.retrieve(read_input(*image), k);
    if (r.json) {
      print_json(res.raw);
      return kExitOk;
    }
    std::vector<std::vector<std::string>> rows;
    int rank = 1;
    for (const auto& c : res.results) {
      rows.push_back({std::to_string(rank++), fixed(c.similarity, 4),
                      c.caption_id ? std::to_string(*c.caption_id) : "seed", shorten(c.caption, 100)});
    }
    print_table({"RANK", "SIMILARITY", "CAPTION_ID", "CAPTION"}, rows);
    return kExitOk;
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("retrieve", "nearest captions of the text bank for an image (POST /v1/retrieve)",
                   std::string("usage: olivia retrieve --image F [--k N]\n"
                               "  --image F   JPEG or PNG ('-' reads stdin)\n"
                               "  --k N       how many captions (default 5)\n") +
                       kRemoteFlagsHelp,
                   run);

}  // namespace olivia::cli
