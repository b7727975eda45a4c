// ClipConfig (sizes from weights, presets), Long-CLIP position stretching and
// ClipModel loading/saving.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "olivia/model/clip.hpp"
#include "olivia/model/error.hpp"

namespace olivia::model {

namespace {
int count_blocks(const SafetensorsFile& f, const std::string& prefix) {
  // names "<prefix><N>.attn.in_proj_weight"
  const std::string suffix = ".attn.in_proj_weight";
  std::set<std::string> ids;
  for (const auto& n : f.names()) {
    if (n.size() <= prefix.size() + suffix.size() || n.compare(0, prefix.size(), prefix) != 0 ||
        n.compare(n.size() - suffix.size(), suffix.size(), suffix) != 0)
      continue;
    const std::string mid = n.substr(prefix.size(), n.size() - prefix.size() - suffix.size());
    if (!mid.empty() && mid.find_first_not_of("0123456789") == std::string::npos) ids.insert(mid);
  }
  return static_cast<int>(ids.size());
}
int dim(const SafetensorsFile& f, const std::string& name, size_t i) {
  const auto& s = f.info(name).shape;
  if (s.size() <= i)
    throw ModelError(ErrorKind::kInvalidArgument,
                     "tensor '" + name + "' has shape " + shape_string(s) + ", too few dims");
  return static_cast<int>(s[i]);
}
}  // namespace

ClipConfig ClipConfig::from_weights(const SafetensorsFile& f) {
  // as CLIP's build_model
  ClipConfig c;
  c.vision_width = dim(f, "visual.conv1.weight", 0);
  c.vision_patch_size = dim(f, "visual.conv1.weight", 3);
  c.vision_layers = count_blocks(f, "visual.transformer.resblocks.");
  const int tokens = dim(f, "visual.positional_embedding", 0);
  const int grid = static_cast<int>(std::lround(std::sqrt(static_cast<double>(tokens - 1))));
  c.image_resolution = grid * c.vision_patch_size;
  c.vision_heads = heads_for_width(c.vision_width);
  c.embed_dim = dim(f, "text_projection", 1);
  c.context_length = dim(f, "positional_embedding", 0);
  c.vocab_size = dim(f, "token_embedding.weight", 0);
  c.text_width = dim(f, "ln_final.weight", 0);
  c.text_heads = heads_for_width(c.text_width);
  c.text_layers = count_blocks(f, "transformer.resblocks.");
  return c;
}

ClipConfig ClipConfig::preset(const std::string& name) {
  ClipConfig c;
  if (name == "lite") {
    c.embed_dim = 128;
    c.image_resolution = 64;
    c.vision_layers = 4;
    c.vision_width = 128;
    c.vision_patch_size = 8;
    c.vision_heads = 2;
    c.context_length = 248;
    c.vocab_size = 4096;
    c.text_width = 128;
    c.text_heads = 2;
    c.text_layers = 4;
  } else if (name == "vitb16") {
    // defaults are ViT-B/16 with CLIP's text transformer and Long-CLIP's 248 positions
  } else {
    throw ModelError(ErrorKind::kInvalidArgument, "unknown CLIP preset '" + name + "' (lite, vitb16)");
  }
  return c;
}

void ClipConfig::validate() const {
  std::vector<std::string> errs;
  auto need = [&](bool ok, const std::string& m) {
    if (!ok) errs.push_back(m);
  };
  need(embed_dim > 0, "embed_dim must be > 0");
  need(vision_patch_size > 0 && image_resolution % vision_patch_size == 0,
       "image_resolution must be a multiple of vision_patch_size");
  need(vision_heads > 0 && vision_width % vision_heads == 0, "vision_width not divisible by vision_heads");
  need(text_heads > 0 && text_width % text_heads == 0, "text_width not divisible by text_heads");
  need(vision_layers >= 0 && text_layers >= 0, "layers must be >= 0");
  need(context_length > 0 && vocab_size > 0, "context_length and vocab_size must be > 0");
  need(pos_keep >= 0 && pos_keep <= context_length, "pos_keep must be in [0, context_length]");
  if (!errs.empty()) {
    std::string m = "invalid CLIP config:";
    for (const auto& e : errs) m += " " + e + ";";
    throw ModelError(ErrorKind::kInvalidArgument, m);
  }
}

Mat stretch_positional_embedding(const Mat& pos, int keep) {
  // Long-CLIP's load_from_clip: keep the first `keep` rows, interpolate x4 between
  // the remaining ones, extrapolate the last 4 from the last difference.
  const int n = static_cast<int>(pos.rows());
  if (n <= keep + 1)
    throw ModelError(ErrorKind::kInvalidArgument, "stretch_positional_embedding: too few positions");
  const int out_n = 4 * n - 3 * keep;
  Mat out(out_n, pos.cols());
  out.topRows(keep) = pos.topRows(keep);
  for (int i = 0; i < n - 1 - keep; ++i) {
    const auto a = pos.row(i + keep), b = pos.row(i + 1 + keep);
    for (int j = 0; j < 4; ++j)
      out.row(4 * i + j + keep) = (static_cast<float>(4 - j) * a + static_cast<float>(j) * b) / 4.0f;
  }
  const auto last = pos.row(n - 1), prev = pos.row(n - 2);
  for (int j = 0; j < 4; ++j)
    out.row(4 * n - 3 * keep - 4 + j) = last + static_cast<float>(j) * (last - prev) / 4.0f;
  return out;
}

// ---- ClipModel ------------------------------------------------------------------
ClipModel::ClipModel(const ClipConfig& c) : visual(c), text(c), logit_scale(std::vector<int64_t>{}), cfg_(c) {
  c.validate();
  logit_scale.value(0, 0) = std::log(1.0f / 0.07f);
}

ParamList ClipModel::parameters() {
  ParamList out;
  visual.parameters(out);
  text.parameters(out);
  out.push_back({"logit_scale", &logit_scale});
  return out;
}

std::shared_ptr<ClipModel> ClipModel::random(const ClipConfig& c, uint64_t seed) {
  auto m = std::make_shared<ClipModel>(c);
  Rng rng(seed);
  m->visual.init(rng);
  m->text.init(rng);
  return m;
}

std::shared_ptr<ClipModel> ClipModel::load(const std::filesystem::path& dir, int stretch_to) {
  const auto f = SafetensorsFile::load(dir / "model.safetensors");
  nlohmann::json j;
  const auto cfg_path = dir / "config.json";
  if (std::filesystem::exists(cfg_path)) {
    std::ifstream in(cfg_path);
    try {
      in >> j;
    } catch (const nlohmann::json::exception& e) {
      throw ModelError(ErrorKind::kCorrupt, cfg_path.string() + ": " + e.what());
    }
  }
  return load(f, j, stretch_to);
}

std::shared_ptr<ClipModel> ClipModel::load(const SafetensorsFile& f, const nlohmann::json& j, int stretch_to) {
  ClipConfig c = ClipConfig::from_weights(f);
  const int file_ctx = c.context_length;
  int target_ctx = file_ctx;  // a checkpoint runs at the context it has
  std::string asked_by;
  if (j.is_object() && !j.empty()) {
    const nlohmann::json& cj = j.contains("clip") ? j["clip"] : j;
    c.vision_heads = cj.value("vision_heads", c.vision_heads);
    c.text_heads = cj.value("text_heads", c.text_heads);
    c.pos_keep = cj.value("pos_keep", c.pos_keep);
    target_ctx = cj.value("context_length", target_ctx);
    if (target_ctx != file_ctx) asked_by = "config.json";
  }
  if (stretch_to > 0) {
    target_ctx = stretch_to;
    asked_by = "the caller";
  }
  c.context_length = target_ctx;
  c.pos_keep = std::min(c.pos_keep, c.context_length);  // a short plain-CLIP table
  auto m = std::make_shared<ClipModel>(c);
  ParamList ps = m->parameters();
  for (const auto& np : ps) {
    if (np.name == "positional_embedding" || np.name == "positional_embedding_res") continue;
    f.read_into(np.name, *np.param);
  }
  // Long-CLIP positions: stretch a short (CLIP 77) table, or copy it to _res.
  Param pos;
  f.read_into("positional_embedding", pos);
  if (file_ctx != target_ctx) {
    if (4 * file_ctx - 3 * c.pos_keep != target_ctx)
      throw ModelError(ErrorKind::kInvalidArgument,
                       "tensor 'positional_embedding' has " + std::to_string(file_ctx) +
                           " positions; cannot stretch to " + std::to_string(target_ctx));
    m->text.positional_embedding.value = stretch_positional_embedding(pos.value, c.pos_keep);
    m->text.positional_embedding_res.value = m->text.positional_embedding.value;
    m->positions_note_ = std::to_string(file_ctx) + " positions stretched to " + std::to_string(target_ctx) +
                         " (Long-CLIP, first " + std::to_string(c.pos_keep) + " kept; asked by " + asked_by + ")";
  } else {
    m->positions_note_ = std::to_string(file_ctx) + " positions as stored";
    m->text.positional_embedding.value = pos.value;
    if (f.contains("positional_embedding_res"))
      f.read_into("positional_embedding_res", m->text.positional_embedding_res);
    else
      m->text.positional_embedding_res.value = pos.value;
  }
  return m;
}

void ClipModel::save(const std::filesystem::path& dir) const {
  std::filesystem::create_directories(dir);
  auto* self = const_cast<ClipModel*>(this);  // parameters() hands out non-const pointers; only read here
  write_safetensors(dir / "model.safetensors", self->parameters(), {{"format", "pt"}});
  nlohmann::json j;
  j["clip"] = {{"embed_dim", cfg_.embed_dim},         {"image_resolution", cfg_.image_resolution},
               {"vision_layers", cfg_.vision_layers}, {"vision_width", cfg_.vision_width},
               {"vision_patch_size", cfg_.vision_patch_size}, {"vision_heads", cfg_.vision_heads},
               {"context_length", cfg_.context_length}, {"vocab_size", cfg_.vocab_size},
               {"text_width", cfg_.text_width},       {"text_heads", cfg_.text_heads},
               {"text_layers", cfg_.text_layers},     {"pos_keep", cfg_.pos_keep}};
  std::ofstream out(dir / "config.json");
  out << j.dump(2) << "\n";
  if (!out) throw ModelError(ErrorKind::kIo, (dir / "config.json").string() + ": write failed");
}

Mat ClipModel::embed_images(const std::vector<float>& images, int batch) const {
  return l2_normalize_forward(visual.encode(images, batch));
}

Mat ClipModel::embed_texts(const std::vector<std::vector<int32_t>>& tokens) const {
  return l2_normalize_forward(text.encode(tokens));
}

}  // namespace olivia::model
