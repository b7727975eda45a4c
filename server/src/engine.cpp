// ServingModel: the pipeline and D_T of one served model version.
#include "olivia/server/engine.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "olivia/model/pipeline.hpp"

namespace olivia::server {

namespace fs = std::filesystem;

const nlohmann::json& ServingModel::card() const { return pipeline->card(); }
int ServingModel::embed_dim() const { return pipeline->clip().config().embed_dim; }
int ServingModel::image_size() const { return pipeline->config().image_size; }

std::shared_ptr<const ServingModel> ServingModel::with_bank(std::shared_ptr<const model::TextBank> b) const {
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
  auto m = std::make_shared<ServingModel>();
  m->version = version;
  m->dir = dir;
  m->pipeline = model::Pipeline::load(dir);
  m->bank = std::make_shared<model::TextBank>(m->embed_dim());
  smoke_plan(*m);
  return m;
}

bool plan_finite(const model::PlanResult& r) {
  if (!std::isfinite(r.command.v) || !std::isfinite(r.command.omega) || !std::isfinite(r.caption_similarity))
    return false;
  if (!r.image_embedding.allFinite()) return false;
  for (const auto& t : r.trajectories) {
    if (!std::isfinite(t.probability) || !std::isfinite(t.score)) return false;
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
  model::PlanRequest req;
  req.image = &image;
  req.lidar = &cloud;
  req.goal = {2.0f, 0.0f, 0.0f};
  req.bank = m.bank.get();
  model::PlanResult out;
  try {
    out = m.pipeline->plan(req);
  } catch (const std::exception& e) {
    throw Error(ErrorKind::kCorrupt, "model version '" + m.version + "': the smoke plan failed: " + e.what());
  }
  if (out.trajectories.empty() || !plan_finite(out)) {
    throw Error(ErrorKind::kCorrupt, "model version '" + m.version +
                                         "': the smoke plan gave a non-finite or empty answer (NaN or infinite weights?)");
  }
}

}  // namespace olivia::server
