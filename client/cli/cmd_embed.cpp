// `olivia embed`: L2-normalised SC-CLIP embeddings of images and texts as JSON.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command.hpp"
#include "olivia/model/clip.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/preprocess.hpp"
#include "olivia/model/tokenizer.hpp"

namespace olivia::cli {
namespace {

namespace om = olivia::model;

// Token id rows "1,2,3;4,5"; sets `error` (and returns what it read) when the text is not that.
std::vector<std::vector<int32_t>> parse_token_ids(const std::string& s, std::string& error) {
  std::vector<std::vector<int32_t>> rows;
  std::stringstream rs(s);
  std::string row;
  while (std::getline(rs, row, ';')) {
    std::vector<int32_t> ids;
    std::stringstream is(row);
    std::string tok;
    while (std::getline(is, tok, ',')) {
      const auto b = tok.find_first_not_of(" \t"), e = tok.find_last_not_of(" \t");
      if (b == std::string::npos) continue;
      tok = tok.substr(b, e - b + 1);
      int32_t v = -1;
      if (tok.find_first_not_of("0123456789") != std::string::npos || !CLI::detail::lexical_cast(tok, v) || v < 0) {
        error = "not a token id: '" + tok + "'";
        return rows;
      }
      ids.push_back(v);
    }
    if (ids.empty()) {
      error = "empty row";
      return rows;
    }
    rows.push_back(std::move(ids));
  }
  return rows;
}

std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorKind::kNotFound, "cannot read image '" + path + "'");
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

nlohmann::json to_json(const om::Mat& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    rows.push_back(std::vector<float>(m.row(i).data(), m.row(i).data() + m.cols()));
  return rows;
}

struct EmbedArgs {
  std::string model_dir;
  std::vector<std::string> images, texts, token_ids;
};

int run_embed(const EmbedArgs& a) {
  const std::string& model_dir = a.model_dir;
  const std::vector<std::string>& images = a.images;
  const std::vector<std::string>& texts = a.texts;
  std::vector<std::vector<int32_t>> token_rows;
  for (const auto& t : a.token_ids) {
    std::string error;
    auto rows = parse_token_ids(t, error);
    token_rows.insert(token_rows.end(), rows.begin(), rows.end());
  }
  if (images.empty() && texts.empty() && token_rows.empty())
    usage_error("give at least one --image, --text or --token-ids");

  const auto model = om::ClipModel::load(model_dir);
  const auto& cfg = model->config();
  nlohmann::json out = nlohmann::json::object();
  if (!images.empty()) {
    om::PreprocessConfig pc;
    pc.image_size = cfg.image_resolution;
    std::vector<float> batch;
    for (const auto& path : images) {
      const auto bytes = read_bytes(path);
      const auto planes = om::preprocess_image(bytes.data(), bytes.size(), pc);
      batch.insert(batch.end(), planes.begin(), planes.end());
    }
    out["image_embeddings"] = to_json(model->embed_images(batch, static_cast<int>(images.size())));
  }
  if (!texts.empty() || !token_rows.empty()) {
    std::vector<std::vector<int32_t>> rows;
    if (!texts.empty()) {
      const auto merges = std::filesystem::path(model_dir) / "merges.txt";
      if (!std::filesystem::exists(merges))
        usage_error("--text needs " + merges.string() + " (or pass --token-ids)");  // exit 2
      const auto tok = om::Tokenizer::from_file(merges);
      for (const auto& t : texts) {
        rows.push_back(tok.token_row(t, static_cast<std::size_t>(cfg.context_length)));
      }
    }
    // input order: --text rows first, then --token-ids rows, each in command-line order
    rows.insert(rows.end(), token_rows.begin(), token_rows.end());
    out["text_embeddings"] = to_json(model->embed_texts(rows));
  }
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

void setup(CLI::App& root) {
  auto a = std::make_shared<EmbedArgs>();
  CLI::App* sub = root.add_subcommand("embed", "SC-CLIP image/text embeddings of a model as JSON");
  sub->footer(
      "Prints one JSON object {\"image_embeddings\": [[...]], \"text_embeddings\": [[...]]} with\n"
      "L2-normalised SC-CLIP embeddings in input order (only the kinds asked for): --text rows first,\n"
      "then --token-ids rows, each in command-line order. --image, --text and --token-ids repeat.");
  sub->add_option("--model", a->model_dir, "model directory: model.safetensors, optional config.json and merges.txt")
      ->required()
      ->check(existing_dir())
      ->type_name("DIR");
  sub->add_option("--image", a->images, "a PNG or JPEG image (CLIP preprocessing at the model's resolution)")
      ->check(existing_file())
      ->allow_extra_args(false)
      ->default_str("")
      ->type_name("FILE");
  sub->add_option("--text", a->texts, "a caption, tokenised with DIR/merges.txt (CLIP BPE)")
      ->allow_extra_args(false)
      ->default_str("")
      ->type_name("STR");
  sub->add_option("--token-ids", a->token_ids,
                  "token id rows separated by ';', ids by ',' (start and end tokens included; the end token "
                  "must be the largest id of its row)")
      ->allow_extra_args(false)
      ->default_str("")
      ->type_name("IDS")
      ->check(CLI::Validator(
          [](std::string& s) {
            std::string error;
            parse_token_ids(s, error);
            return error;
          },
          "", "TOKEN_IDS"));
  on_run(sub, [a] { return run_embed(*a); });
}

}  // namespace

OLIVIA_CLI_COMMAND("embed", setup);

}  // namespace olivia::cli
