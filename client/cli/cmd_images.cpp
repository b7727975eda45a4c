// olivia images: the LLU buffer and uploads (list, upload, get, content, delete,
// caption). Operator role.
#include <filesystem>
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

client::ListOptions list_options(Args& a) {
  client::ListOptions o;
  if (auto s = a.value("--status")) o.filters["status"] = *s;
  if (auto s = a.value("--robot-id")) o.filters["robot_id"] = *s;
  if (auto s = a.value("--limit")) o.limit = parse_int(*s, "--limit");
  if (auto s = a.value("--cursor")) o.cursor = *s;
  return o;
}

std::vector<std::string> image_row(const client::Image& i) {
  return {std::to_string(i.id), i.status, i.robot_id.value_or("-"),
          std::to_string(i.width) + "x" + std::to_string(i.height), i.origin, i.sha256.substr(0, 12), i.created_at};
}
const std::vector<std::string> kImageHeader = {"ID", "STATUS", "ROBOT", "SIZE", "ORIGIN", "SHA256", "CREATED"};

int list(Args& a, Remote& r) {
  auto opt = list_options(a);
  bool all = a.flag("--all");
  a.positional();
  client::Api api(r.config);
  std::vector<client::Image> items;
  nlohmann::json raw = nlohmann::json::array();
  std::string next;
  do {
    auto page = api.list_images(opt);
    for (auto& i : page.items) {
      raw.push_back(i.raw);
      items.push_back(std::move(i));
    }
    next = opt.cursor = page.next_cursor;
  } while (all && !next.empty());
  if (r.json) {
    print_json({{"images", raw}, {"next_cursor", next.empty() ? nlohmann::json() : nlohmann::json(next)}});
    return kExitOk;
  }
  std::vector<std::vector<std::string>> rows;
  for (const auto& i : items) rows.push_back(image_row(i));
  print_table(kImageHeader, rows);
  if (!next.empty()) std::cout << "more: --cursor " << next << '\n';
  return kExitOk;
}

int upload(Args& a, Remote& r) {
  std::string robot = a.value("--robot-id").value_or("");
  auto files = a.positional();
  if (files.empty()) usage_error("images upload needs one or more image files");
  std::vector<client::UploadImage> up;
  for (const auto& f : files) {
    up.push_back({read_input(f), std::filesystem::path(f).filename().string(), robot});
  }
  client::Api api(r.config);
  auto images = api.upload_images(up);
  if (r.json) {
    nlohmann::json raw = nlohmann::json::array();
    for (const auto& i : images) raw.push_back(i.raw);
    print_json({{"images", raw}});
    return kExitOk;
  }
  std::vector<std::vector<std::string>> rows;
  for (const auto& i : images) {
    auto row = image_row(i);
    row.push_back(i.created ? "new" : "duplicate");
    rows.push_back(row);
  }
  auto header = kImageHeader;
  header.push_back("UPLOAD");
  print_table(header, rows);
  return kExitOk;
}

int run(const std::vector<std::string>& args) {
  if (args.empty()) usage_error("images needs a subcommand: list, upload, get, content, delete, caption");
  const std::string sub = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  return run_remote("images " + sub, rest, [&](Args& a, Remote& r) -> int {
    if (sub == "list") return list(a, r);
    if (sub == "upload") return upload(a, r);
    if (sub == "get" || sub == "content" || sub == "delete" || sub == "caption") {
      std::string output = a.value("--output").value_or("-");
      std::optional<std::string> long_text = a.value("--long"), short_text = a.value("--short");
      std::string source = a.value("--source").value_or("");
      auto pos = a.positional();
      if (pos.size() != 1) usage_error("images " + sub + " needs one image id");
      auto id = parse_id(pos[0], "image id");
      client::Api api(r.config);
      if (sub == "get") {
        auto i = api.get_image(id);
        if (r.json) print_json(i.raw);
        else print_table(kImageHeader, {image_row(i)});
      } else if (sub == "content") {
        write_output(output, api.get_image_content(id));
      } else if (sub == "delete") {
        api.delete_image(id);
        if (r.json) print_json({{"deleted", id}});
        else std::cout << "deleted image " << id << '\n';
      } else {
        if (!long_text || !short_text) usage_error("images caption needs --long TEXT --short TEXT");
        auto c = api.add_caption(id, *long_text, *short_text, source);
        if (r.json) print_json(c.raw);
        else std::cout << "caption " << c.id << " (" << c.status << ") on image " << c.image_id << '\n';
      }
      return kExitOk;
    }
    usage_error("images: unknown subcommand '" + sub + "'");
  });
}

}  // namespace

OLIVIA_CLI_COMMAND("images", "the server's image buffer: list, upload, get, content, delete, caption",
                   std::string("usage: olivia images list [--status buffered|captioned|trained|rejected]\n"
                               "                          [--robot-id R] [--limit N] [--cursor C] [--all]\n"
                               "       olivia images upload FILE... [--robot-id R]   (dedup by sha256)\n"
                               "       olivia images get ID\n"
                               "       olivia images content ID [--output F]\n"
                               "       olivia images delete ID\n"
                               "       olivia images caption ID --long TEXT --short TEXT [--source operator:NAME]\n") +
                       kRemoteFlagsHelp,
                   run);

}  // namespace olivia::cli
