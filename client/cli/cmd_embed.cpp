// `olivia embed`: L2-normalised SC-CLIP embeddings of images and texts as JSON.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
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

constexpr const char* kUsage =
    "usage: olivia embed --model DIR [--image FILE]... [--text STR]... [--token-ids \"1,2,3;4,5\"]\n"
    "\n"
    "Prints one JSON object {\"image_embeddings\": [[...]], \"text_embeddings\": [[...]]}\n"
    "with L2-normalised SC-CLIP embeddings in input order (only the kinds asked for).\n"
    "  --model DIR      model directory: model.safetensors, optional config.json and merges.txt\n"
    "  --image FILE     a PNG or JPEG image (CLIP preprocessing at the model's resolution)\n"
    "  --text STR       a caption, tokenised with DIR/merges.txt (CLIP BPE)\n"
    "  --token-ids IDS  token id rows separated by ';', ids by ',' (start and end tokens\n"
    "                   included; the end token must be the largest id of its row)";

[[noreturn]] void usage_error(const std::string& msg) {
  throw Error(ErrorKind::kInvalidArgument, msg + " (see olivia embed --help)");
}

std::vector<std::vector<int32_t>> parse_token_ids(const std::string& s) {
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
      try {
        std::size_t used = 0;
        const long v = std::stol(tok, &used);
        if (used != tok.size() || v < 0 || v > INT32_MAX) throw std::invalid_argument(tok);
        ids.push_back(static_cast<int32_t>(v));
      } catch (const std::exception&) {
        usage_error("--token-ids: not a token id: '" + tok + "'");
      }
    }
    if (ids.empty()) usage_error("--token-ids: empty row");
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

int run_embed(const std::vector<std::string>& args) {
  std::string model_dir;
  std::vector<std::string> images, texts;
  std::vector<std::vector<int32_t>> token_rows;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    auto value = [&]() -> const std::string& {
      if (i + 1 >= args.size()) usage_error(a + " needs a value");
      return args[++i];
    };
    if (a == "--model") model_dir = value();
    else if (a == "--image") images.push_back(value());
    else if (a == "--text") texts.push_back(value());
    else if (a == "--token-ids") {
      auto rows = parse_token_ids(value());
      token_rows.insert(token_rows.end(), rows.begin(), rows.end());
    } else usage_error("unknown option '" + a + "'");
  }
  if (model_dir.empty()) usage_error("--model is required");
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
        usage_error("--text needs " + merges.string() + " (or pass --token-ids)");
      const auto tok = om::Tokenizer::from_file(merges);
      for (const auto& t : texts) {
        auto ids = tok.tokenize(t, static_cast<std::size_t>(cfg.context_length));
        while (!ids.empty() && ids.back() == 0) ids.pop_back();  // padding after the end token
        rows.push_back(std::move(ids));
      }
    }
    // input order: --text rows first, then --token-ids rows, each in command-line order
    rows.insert(rows.end(), token_rows.begin(), token_rows.end());
    out["text_embeddings"] = to_json(model->embed_texts(rows));
  }
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

}  // namespace

OLIVIA_CLI_COMMAND("embed", "SC-CLIP image/text embeddings of a model as JSON", kUsage, run_embed);

}  // namespace olivia::cli
