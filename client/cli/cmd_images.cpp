// olivia images: the LLU buffer and uploads (list, upload, get, content, delete,
// caption). Operator role.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <iostream>

#include "command.hpp"
#include "remote.hpp"

namespace olivia::cli {
namespace {

struct ImagesArgs {
  bool json = false, all = false;
  std::string status, robot_id, cursor, output = "-", long_text, short_text, source;
  int limit = 0;
  std::int64_t id = 0;
  std::vector<std::string> files;
};

client::ListOptions list_options(const ImagesArgs& a) {
  client::ListOptions o;
  if (!a.status.empty()) o.filters["status"] = a.status;
  if (!a.robot_id.empty()) o.filters["robot_id"] = a.robot_id;
  if (a.limit > 0) o.limit = a.limit;
  o.cursor = a.cursor;
  return o;
}

std::vector<std::string> image_row(const client::Image& i) {
  return {std::to_string(i.id), i.status, i.robot_id.value_or("-"),
          std::to_string(i.width) + "x" + std::to_string(i.height), i.origin, i.sha256.substr(0, 12), i.created_at};
}
const std::vector<std::string> kImageHeader = {"ID", "STATUS", "ROBOT", "SIZE", "ORIGIN", "SHA256", "CREATED"};

int list(const ImagesArgs& a, Remote& r) {
  auto opt = list_options(a);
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
  } while (a.all && !next.empty());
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

int upload(const ImagesArgs& a, Remote& r) {
  std::vector<client::UploadImage> up;
  for (const auto& f : a.files) {
    up.push_back({read_input(f), std::filesystem::path(f).filename().string(), a.robot_id});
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

int one(const std::string& sub, const ImagesArgs& a, Remote& r) {
  client::Api api(r.config);
  if (sub == "get") {
    auto i = api.get_image(a.id);
    if (r.json) print_json(i.raw);
    else print_table(kImageHeader, {image_row(i)});
  } else if (sub == "content") {
    write_output(a.output, api.get_image_content(a.id));
  } else if (sub == "delete") {
    api.delete_image(a.id);
    if (r.json) print_json({{"deleted", a.id}});
    else std::cout << "deleted image " << a.id << '\n';
  } else {
    auto c = api.add_caption(a.id, a.long_text, a.short_text, a.source);
    if (r.json) print_json(c.raw);
    else std::cout << "caption " << c.id << " (" << c.status << ") on image " << c.image_id << '\n';
  }
  return kExitOk;
}

void setup(CLI::App& root) {
  auto a = std::make_shared<ImagesArgs>();
  CLI::App* images =
      root.add_subcommand("images", "the server's image buffer: list, upload, get, content, delete, caption");
  images->require_subcommand(1);
  images->footer(kRemoteFooter);
  auto remote = [a](CLI::App* sub, std::function<int(const ImagesArgs&, Remote&)> body) {
    add_json_flag(sub, a->json);
    on_run(sub, [a, body = std::move(body), name = "images " + sub->get_name()] {
      return run_remote(name, a->json, [&](Remote& r) -> int { return body(*a, r); });
    });
  };
  auto id = [a](CLI::App* sub) {
    add_id(sub, a->id, "image id");
  };

  CLI::App* ls = images->add_subcommand("list", "list the buffered images");
  ls->add_option("--status", a->status, "only images with this status")
      ->check(CLI::IsMember({"buffered", "captioned", "trained", "rejected"}))
      ->type_name("S");
  ls->add_option("--robot-id", a->robot_id, "only images from this robot")->type_name("R");
  ls->add_option("--limit", a->limit, "images per page (default: the server's)")
      ->check(CLI::Range(1, 100000))
      ->default_str("")
      ->type_name("N");
  ls->add_option("--cursor", a->cursor, "the page after this cursor")->type_name("C");
  ls->add_flag("--all", a->all, "follow the cursors to the last page");
  remote(ls, list);

  CLI::App* up = images->add_subcommand("upload", "upload image files (deduplicated by sha256)");
  up->add_option("FILE", a->files, "PNG or JPEG files ('-' reads stdin)")->required()->check(file_or_stdin());
  up->add_option("--robot-id", a->robot_id, "the robot the images come from")->type_name("R");
  remote(up, upload);

  CLI::App* get = images->add_subcommand("get", "show one image's record");
  id(get);
  remote(get, [](const ImagesArgs& x, Remote& r) { return one("get", x, r); });
  CLI::App* content = images->add_subcommand("content", "the image's bytes");
  id(content);
  content->add_option("--output", a->output, "write them to F ('-': stdout)")->type_name("F");
  remote(content, [](const ImagesArgs& x, Remote& r) { return one("content", x, r); });
  CLI::App* del = images->add_subcommand("delete", "delete an image and its captions");
  id(del);
  remote(del, [](const ImagesArgs& x, Remote& r) { return one("delete", x, r); });
  CLI::App* cap = images->add_subcommand("caption", "add a caption to an image");
  id(cap);
  cap->add_option("--long", a->long_text, "the long caption")->required()->type_name("TEXT");
  cap->add_option("--short", a->short_text, "the short caption")->required()->type_name("TEXT");
  cap->add_option("--source", a->source, "who wrote it (default operator:<the token's name>)")
      ->type_name("S");
  remote(cap, [](const ImagesArgs& x, Remote& r) { return one("caption", x, r); });
}

}  // namespace

OLIVIA_CLI_COMMAND("images", setup);

}  // namespace olivia::cli
