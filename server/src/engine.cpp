// ServingModel: encoders, tokenizer, planner and D_T of one model version.
#include "olivia/server/engine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <numeric>
#include <random>
#include <string_view>
#include <unordered_map>

#include "olivia/model/ops.hpp"
#include "olivia/model/pipeline.hpp"

namespace olivia::server {

namespace fs = std::filesystem;
using model::Mat;
using model::RowVec;

namespace {
double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

// ---- BankIndex ------------------------------------------------------------------

BankIndex::BankIndex(std::string model_version, std::vector<Entry> entries, Mat rows)
    : model_version_(std::move(model_version)), entries_(std::move(entries)), rows_(std::move(rows)) {
  if (static_cast<std::size_t>(rows_.rows()) != entries_.size()) {
    throw Error(ErrorKind::kInternal, "bank: rows and entries differ in number");
  }
}

std::vector<BankIndex::Hit> BankIndex::top_k(const RowVec& query, int k) const {
  std::vector<Hit> out;
  if (entries_.empty() || k <= 0 || query.cols() != rows_.cols()) return out;
  const Eigen::VectorXf sims = rows_ * query.transpose();
  std::vector<int> idx(static_cast<std::size_t>(sims.size()));
  std::iota(idx.begin(), idx.end(), 0);
  const auto kk = std::min<std::size_t>(static_cast<std::size_t>(k), idx.size());
  std::partial_sort(idx.begin(), idx.begin() + static_cast<std::ptrdiff_t>(kk), idx.end(), [&](int a, int b) {
    return sims[a] > sims[b] || (sims[a] == sims[b] && a < b);
  });
  for (std::size_t i = 0; i < kk; ++i) out.push_back({idx[i], sims[idx[i]]});
  return out;
}

// ---- ServingModel -------------------------------------------------------------------

RowVec ServingModel::embed_image(const model::RgbImage& image) const {
  auto chw = model::preprocess_rgb(image, preprocess);
  Mat e = clip->embed_images(chw, 1);
  return e.row(0);
}

std::vector<std::vector<std::int32_t>> ServingModel::tokenize(const std::vector<std::string>& texts) const {
  return pipeline->tokenize(texts);  // one tokenisation rule: the pipeline's
}

Mat ServingModel::embed_token_ids(const std::vector<std::vector<std::int32_t>>& rows) const {
  return clip->embed_texts(rows);
}

Mat ServingModel::embed_texts(const std::vector<std::string>& texts) const {
  if (texts.empty()) return Mat(0, embed_dim());
  return clip->embed_texts(tokenize(texts));
}

Mat embed_texts_chunked(const ServingModel& m, const std::vector<std::string>& texts) {
  // Texts of the version's own bank (bank.jsonl) were embedded when it loaded (or come
  // from its bank.safetensors): their rows are reused, only the others are encoded.
  const model::TextBank& own = m.pipeline->bank();
  std::unordered_map<std::string_view, Eigen::Index> row_of;
  for (std::size_t i = 0; i < own.size(); ++i) row_of.emplace(own.caption(i), static_cast<Eigen::Index>(i));
  Mat out(static_cast<Eigen::Index>(texts.size()), m.embed_dim());
  std::vector<std::size_t> todo;
  for (std::size_t i = 0; i < texts.size(); ++i) {
    const auto it = row_of.find(texts[i]);
    if (it != row_of.end()) out.row(static_cast<Eigen::Index>(i)) = own.embeddings().row(it->second);
    else todo.push_back(i);
  }
  for (std::size_t i = 0; i < todo.size(); i += 64) {
    const std::size_t n = std::min<std::size_t>(64, todo.size() - i);
    std::vector<std::string> chunk;
    for (std::size_t j = 0; j < n; ++j) chunk.push_back(texts[todo[i + j]]);
    const Mat e = m.embed_texts(chunk);
    for (std::size_t j = 0; j < n; ++j) out.row(static_cast<Eigen::Index>(todo[i + j])) = e.row(static_cast<Eigen::Index>(j));
  }
  return out;
}

PlanOutput ServingModel::plan(const PlanInput& in, const BankIndex* b) const {
  if (!b) b = bank.get();
  PlanOutput out;
  auto t0 = std::chrono::steady_clock::now();
  out.image_embedding = embed_image(*in.image);
  out.t_image_encoder = ms_since(t0);
  t0 = std::chrono::steady_clock::now();
  std::string caption;
  if (b) {
    auto hits = b->top_k(out.image_embedding, 1);
    if (!hits.empty()) {
      out.bank_index = hits[0].index;
      out.similarity = hits[0].similarity;
      caption = b->entry(static_cast<std::size_t>(hits[0].index)).text;
    }
  }
  out.t_retrieve = ms_since(t0);
  const auto& p = *pipeline;
  model::TextBank one(embed_dim());
  if (out.bank_index >= 0) one.add(caption, b->rows().row(out.bank_index));
  model::PlanRequest req;
  req.image_embedding = &out.image_embedding;  // encoded once, above
  req.lidar = in.lidar;
  req.goal = in.goal;
  req.goal_has_phi = in.goal_has_phi;
  req.v_now = in.v;
  req.omega_now = in.omega;
  req.shield = in.shield;
  req.bank = &one;
  const model::PlanResult r = p.plan(req);
  for (const auto& t : r.trajectories) {
    PlanOutput::Trajectory tr;
    for (const auto& pose : t.poses) tr.poses.push_back({pose[0], pose[1], pose[2]});
    tr.score = t.probability;
    out.trajectories.push_back(std::move(tr));
  }
  out.selected = r.selected;
  out.pose_dt = p.config().tpn.dt;
  out.goal = r.goal;
  out.shield = r.shield;
  out.v = r.command.v;
  out.omega = r.command.omega;
  out.t_tpn = r.timings.tpn;
  out.t_tsm = r.timings.tsm;
  return out;
}

std::shared_ptr<const ServingModel> ServingModel::with_bank(std::shared_ptr<const BankIndex> b) const {
  auto m = std::make_shared<ServingModel>(*this);
  m->bank = std::move(b);
  return m;
}

std::vector<std::string> read_seed_captions(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw Error(ErrorKind::kNotFound, "seed captions: cannot read " + file.string());
  std::vector<std::string> out;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    if (line[0] == '{') {
      auto j = nlohmann::json::parse(line, nullptr, false);
      if (!j.is_object()) continue;
      if (j.contains("split") && j["split"].is_string() && j["split"] != "train") continue;
      for (const char* key : {"caption", "long", "caption_long"}) {
        if (j.contains(key) && j[key].is_string() && !j[key].get<std::string>().empty()) {
          out.push_back(j[key].get<std::string>());
          break;
        }
      }
    } else {
      out.push_back(line);
    }
  }
  return out;
}

std::vector<std::string> random_subset(std::vector<std::string> captions, std::size_t n, std::uint64_t seed) {
  std::sort(captions.begin(), captions.end());
  captions.erase(std::unique(captions.begin(), captions.end()), captions.end());
  std::mt19937_64 rng(seed);
  std::shuffle(captions.begin(), captions.end(), rng);
  if (captions.size() > n) captions.resize(n);
  return captions;
}

std::shared_ptr<const ServingModel> load_serving_model(const fs::path& dir, const std::string& version) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw Error(ErrorKind::kNotFound, "model directory " + dir.string() + " does not exist");
  }
  for (const char* f : {"config.json", "model.safetensors"}) {
    if (!fs::is_regular_file(dir / f, ec)) {
      throw Error(ErrorKind::kNotFound, "model directory " + dir.string() + " has no " + f);
    }
  }
  auto m = std::make_shared<ServingModel>();
  m->version = version;
  m->dir = dir;
  auto read_json = [&](const char* name, bool required) {
    std::ifstream in(dir / name);
    if (!in) {
      if (required) throw Error(ErrorKind::kNotFound, dir.string() + "/" + name + " is unreadable");
      return nlohmann::json::object();
    }
    auto j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded()) throw Error(ErrorKind::kCorrupt, dir.string() + "/" + name + " is not valid JSON");
    return j;
  };
  m->config = read_json("config.json", true);
  m->card = read_json("card.json", false);
  if (!m->config.contains("tpn") || !m->config.contains("tsm")) {
    throw Error(ErrorKind::kCorrupt, dir.string() + "/config.json has no tpn and tsm sections: "
                                     "not a complete OLiVia-Nav model version (see model/README.md)");
  }
  // One copy of the weights: the encoders and tokenizer are the pipeline's own.
  m->pipeline = model::Pipeline::load(dir);
  m->clip = std::shared_ptr<const model::ClipModel>(m->pipeline, &m->pipeline->clip());
  m->tokenizer = std::shared_ptr<const model::Tokenizer>(m->pipeline, &m->pipeline->tokenizer());
  m->context_length = m->pipeline->config().context_length;
  m->preprocess = m->pipeline->preprocess_config();
  if (fs::is_regular_file(dir / "bank.jsonl", ec)) m->seed_captions = read_seed_captions(dir / "bank.jsonl");
  m->bank = std::make_shared<BankIndex>(version, std::vector<BankIndex::Entry>{}, Mat(0, m->embed_dim()));
  smoke_plan(*m);
  return m;
}

bool plan_output_finite(const PlanOutput& out) {
  if (!std::isfinite(out.v) || !std::isfinite(out.omega) || !std::isfinite(out.similarity)) return false;
  if (!out.image_embedding.allFinite()) return false;
  for (const auto& t : out.trajectories) {
    if (!std::isfinite(t.score)) return false;
    for (const auto& p : t.poses) {
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) return false;
    }
  }
  return true;
}

void smoke_plan(const ServingModel& m) {
  model::RgbImage image;
  image.width = 64;
  image.height = 48;
  image.pixels.assign(static_cast<std::size_t>(image.width * image.height * 3), 128);
  model::PointCloud cloud;
  for (int i = 0; i < 360; i += 3) {
    const float a = static_cast<float>(i) * 3.14159265f / 180.0f;
    cloud.push_back({3.0f * std::cos(a), 3.0f * std::sin(a), 0.2f});
  }
  PlanInput in;
  in.image = &image;
  in.lidar = &cloud;
  in.goal = {2.0f, 0.0f, 0.0f};
  PlanOutput out;
  try {
    out = m.plan(in);
  } catch (const std::exception& e) {
    throw Error(ErrorKind::kCorrupt, "model version '" + m.version + "': the smoke plan failed: " + e.what());
  }
  if (out.trajectories.empty() || !plan_output_finite(out)) {
    throw Error(ErrorKind::kCorrupt, "model version '" + m.version +
                                         "': the smoke plan gave a non-finite or empty answer (NaN or infinite weights?)");
  }
}

}  // namespace olivia::server
