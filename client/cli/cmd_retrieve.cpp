// olivia retrieve: the k nearest captions of the text bank D_T for an image.
#include <iostream>
#include <memory>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

struct RetrieveArgs {
  std::string image;
  int k = 5;
  bool json = false;
};

int run(const RetrieveArgs& a) {
  return run_remote("retrieve", a.json, [&](Remote& r) -> int {
    client::Api api(r.config);
    auto res = api.retrieve(read_input(a.image), a.k);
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

void setup(CLI::App& root) {
  auto a = std::make_shared<RetrieveArgs>();
  CLI::App* sub = root.add_subcommand("retrieve", "nearest captions of the text bank for an image (POST /v1/retrieve)");
  sub->footer(kRemoteFooter);
  sub->add_option("--image", a->image, "JPEG or PNG ('-' reads stdin)")->required()->check(file_or_stdin());
  sub->add_option("--k", a->k, "how many captions (the server caps it)")->check(CLI::Range(1, 1000000))->type_name("N");
  add_json_flag(sub, a->json);
  on_run(sub, [a] { return run(*a); });
}

}  // namespace

OLIVIA_CLI_COMMAND("retrieve", setup);

}  // namespace olivia::cli
