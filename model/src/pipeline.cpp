// The inference pipeline (paper Fig. 1): SCIE -> D_T retrieval -> TPN -> TSM -> NC.
#include "olivia/model/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string_view>
#include <unordered_map>

#include "olivia/base/file_io.hpp"
#include "olivia/model/bpe_trainer.hpp"
#include "olivia/model/error.hpp"
#include "olivia/model/safetensors.hpp"

namespace olivia::model {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

nlohmann::json read_json(const std::filesystem::path& p) {
  std::ifstream in(p);
  if (!in) throw ModelError(ErrorKind::kNotFound, p.string() + ": cannot be read");
  try {
    nlohmann::json j;
    in >> j;
    return j;
  } catch (const nlohmann::json::exception& e) {
    throw ModelError(ErrorKind::kCorrupt, p.string() + ": " + e.what());
  }
}

std::vector<std::string> read_bank_file(const std::filesystem::path& p) {
  std::vector<std::string> out;
  std::ifstream in(p);
  if (!in) return out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    try {
      out.push_back(nlohmann::json::parse(line).at("caption").get<std::string>());
    } catch (const nlohmann::json::exception& e) {
      throw ModelError(ErrorKind::kCorrupt, p.string() + ":" + std::to_string(n) + ": " + e.what());
    }
  }
  return out;
}

// FNV-1a (64 bit) over everything a bank embedding depends on: the text encoder's
// tensors (names and values), the BPE merges, the token context and the captions.
class Fingerprint {
 public:
  void add(const void* data, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) h_ = (h_ ^ b[i]) * 1099511628211ull;
  }
  void add(std::string_view s) {
    add(s.data(), s.size());
    add("\n", 1);
  }
  std::string hex() const {
    std::ostringstream o;
    o << std::hex << h_;
    return o.str();
  }

 private:
  std::uint64_t h_ = 14695981039346656037ull;
};

std::string bank_fingerprint(const Pipeline& p, const std::string& merges, const std::vector<std::string>& captions) {
  Fingerprint f;
  auto* clip = const_cast<ClipModel*>(&p.clip());  // parameters() hands out non-const pointers; only read here
  for (const auto& np : clip->parameters()) {
    if (np.name.rfind("visual.", 0) == 0 || np.name == "logit_scale") continue;
    f.add(np.name);
    f.add(np.param->value.data(), static_cast<std::size_t>(np.param->value.size()) * sizeof(float));
  }
  f.add(merges);
  const int ctx = std::min(p.config().context_length, p.clip().config().context_length);
  f.add(&ctx, sizeof ctx);
  for (const auto& c : captions) f.add(c);
  return f.hex();
}

constexpr const char* kBankCache = "bank.safetensors";
constexpr const char* kBankFingerprint = "olivia_bank_fingerprint";

// The bank of a version directory: its cached embeddings when they were computed with
// exactly this text encoder, tokenizer and these captions, else embedded now.
TextBank load_or_build_bank(const Pipeline& p, const std::filesystem::path& dir,
                            const std::vector<std::string>& captions, bool* from_cache) {
  *from_cache = false;
  if (captions.empty()) return TextBank(p.clip().config().embed_dim);
  const auto cache = dir / kBankCache;
  if (std::filesystem::is_regular_file(cache)) {
    try {
      const auto f = SafetensorsFile::load(cache);
      const auto it = f.metadata().find(kBankFingerprint);
      const int d = p.clip().config().embed_dim;
      if (it != f.metadata().end() && f.contains("embeddings") &&
          it->second == bank_fingerprint(p, read_file(dir / "merges.txt"), captions)) {
        Param e(std::vector<int64_t>{static_cast<int64_t>(captions.size()), d});
        f.read_into("embeddings", e);
        TextBank b(d);
        b.add_all(captions, e.value);
        *from_cache = true;
        return b;
      }
    } catch (const ModelError&) {
      // a stale or damaged cache is only a cache: embed below
    } catch (const IoError&) {
      // an unreadable cache or merges.txt: embed below too
    }
  }
  return p.build_bank(captions);
}

}  // namespace

void to_json(nlohmann::json& j, const InputMask& m) {
  j = {{"zero_image", m.zero_image}, {"zero_lidar", m.zero_lidar}, {"zero_goal", m.zero_goal},
       {"zero_text", m.zero_text}};
}
void from_json(const nlohmann::json& j, InputMask& m) {
  m.zero_image = j.value("zero_image", false);
  m.zero_lidar = j.value("zero_lidar", false);
  m.zero_goal = j.value("zero_goal", false);
  m.zero_text = j.value("zero_text", false);
}

nlohmann::json pipeline_config_json(const ClipConfig& c, const PipelineConfig& p) {
  nlohmann::json j;
  j["clip"] = {{"embed_dim", c.embed_dim},         {"image_resolution", c.image_resolution},
               {"vision_layers", c.vision_layers}, {"vision_width", c.vision_width},
               {"vision_patch_size", c.vision_patch_size}, {"vision_heads", c.vision_heads},
               {"context_length", c.context_length}, {"vocab_size", c.vocab_size},
               {"text_width", c.text_width},       {"text_heads", c.text_heads},
               {"text_layers", c.text_layers},     {"pos_keep", c.pos_keep}};
  j["tpn"] = p.tpn;
  j["tsm"] = p.tsm;
  const ControllerConfig& k = p.controller;
  j["controller"] = {{"v_max", k.v_max}, {"v_min", k.v_min}, {"omega_max", k.omega_max},
                     {"a_max", k.a_max}, {"alpha_max", k.alpha_max}, {"control_dt", k.control_dt},
                     {"lookahead", k.lookahead}, {"kp_v", k.kp_v}, {"ki_v", k.ki_v}, {"kd_v", k.kd_v},
                     {"kp_w", k.kp_w}, {"ki_w", k.ki_w}, {"kd_w", k.kd_w}};
  j["inputs"] = p.inputs;
  j["preprocess"] = {{"image_size", p.image_size}, {"mean", kClipMean}, {"std", kClipStd},
                     {"filter", "pil_bicubic"}};
  j["tokenizer"] = {{"context_length", p.context_length}, {"merges", "merges.txt"}};
  j["dt"] = p.tpn.dt;
  j["k"] = p.tpn.k;
  return j;
}

PipelineConfig pipeline_config_from_json(const nlohmann::json& j) {
  PipelineConfig p;
  if (j.contains("tpn")) p.tpn = j["tpn"].get<TpnConfig>();
  if (j.contains("tsm")) p.tsm = j["tsm"].get<TsmConfig>();
  if (j.contains("inputs")) p.inputs = j["inputs"].get<InputMask>();
  if (j.contains("controller")) {
    const auto& k = j["controller"];
    ControllerConfig& c = p.controller;
    c.v_max = k.value("v_max", c.v_max);
    c.v_min = k.value("v_min", c.v_min);
    c.omega_max = k.value("omega_max", c.omega_max);
    c.a_max = k.value("a_max", c.a_max);
    c.alpha_max = k.value("alpha_max", c.alpha_max);
    c.control_dt = k.value("control_dt", c.control_dt);
    c.lookahead = k.value("lookahead", c.lookahead);
    c.kp_v = k.value("kp_v", c.kp_v);
    c.ki_v = k.value("ki_v", c.ki_v);
    c.kd_v = k.value("kd_v", c.kd_v);
    c.kp_w = k.value("kp_w", c.kp_w);
    c.ki_w = k.value("ki_w", c.ki_w);
    c.kd_w = k.value("kd_w", c.kd_w);
  }
  if (j.contains("preprocess")) p.image_size = j["preprocess"].value("image_size", p.image_size);
  if (j.contains("tokenizer")) p.context_length = j["tokenizer"].value("context_length", p.context_length);
  return p;
}

std::shared_ptr<const Pipeline> Pipeline::load(const std::filesystem::path& dir) {
  for (const char* f : {"config.json", "model.safetensors", "merges.txt"})
    if (!std::filesystem::exists(dir / f))
      throw ModelError(ErrorKind::kNotFound, (dir / f).string() + ": missing from the model version");
  // Each file is read and parsed once.
  const nlohmann::json cj = read_json(dir / "config.json");
  if (!cj.is_object() || !cj.contains("tpn") || !cj.contains("tsm"))
    throw ModelError(ErrorKind::kCorrupt, (dir / "config.json").string() +
                                              " has no tpn and tsm sections: not a complete OLiVia-Nav model "
                                              "version (see model/README.md)");
  PipelineConfig cfg = pipeline_config_from_json(cj);
  const auto f = SafetensorsFile::load(dir / "model.safetensors");
  auto clip = ClipModel::load(f, cj);
  cfg.image_size = clip->config().image_resolution;
  Tpn tpn(cfg.tpn);
  Tsm tsm(cfg.tsm);
  ParamList ps;
  tpn.parameters(ps);
  tsm.parameters(ps);
  f.read_all(ps);
  TokenizerOptions to;
  Tokenizer tok = Tokenizer::from_file(dir / "merges.txt", to);
  if (static_cast<int>(tok.vocab_size()) > clip->config().vocab_size)
    throw ModelError(ErrorKind::kInvalidArgument, (dir / "merges.txt").string() +
                                                      ": vocabulary larger than token_embedding");
  auto p = assemble(std::move(clip), std::move(tok), std::move(tpn), std::move(tsm), cfg);
  p->bank_ = load_or_build_bank(*p, dir, read_bank_file(dir / "bank.jsonl"), &p->bank_from_cache_);
  p->dir_ = dir;
  if (std::filesystem::exists(dir / "card.json")) p->card_ = read_json(dir / "card.json");
  return p;
}

std::shared_ptr<Pipeline> Pipeline::assemble(std::shared_ptr<const ClipModel> clip, Tokenizer tokenizer, Tpn tpn,
                                             Tsm tsm, PipelineConfig config) {
  if (!clip) throw ModelError(ErrorKind::kInvalidArgument, "pipeline: no CLIP model");
  if (tpn.config().embed_dim != clip->config().embed_dim || tsm.config().embed_dim != clip->config().embed_dim)
    throw ModelError(ErrorKind::kInvalidArgument, "pipeline: TPN/TSM embed_dim differs from CLIP's");
  std::shared_ptr<Pipeline> p(new Pipeline());
  p->clip_ = std::move(clip);
  p->tokenizer_ = std::move(tokenizer);
  p->tpn_ = std::move(tpn);
  p->tsm_ = std::move(tsm);
  config.image_size = p->clip_->config().image_resolution;
  p->config_ = config;
  p->bank_ = TextBank(p->clip_->config().embed_dim);
  return p;
}

std::shared_ptr<const Pipeline> Pipeline::from_parts(std::shared_ptr<const ClipModel> clip,
                                                     Tokenizer tokenizer, Tpn tpn, Tsm tsm,
                                                     PipelineConfig config,
                                                     std::vector<std::string> bank_captions) {
  auto p = assemble(std::move(clip), std::move(tokenizer), std::move(tpn), std::move(tsm), std::move(config));
  if (!bank_captions.empty()) p->bank_ = p->build_bank(bank_captions);
  return p;
}

PreprocessConfig Pipeline::preprocess_config() const {
  PreprocessConfig c;
  c.image_size = config_.image_size;
  return c;
}

int Pipeline::text_context() const { return std::max(2, std::min(config_.context_length, clip_->config().context_length)); }

Mat Pipeline::embed_token_rows(const std::vector<std::vector<std::int32_t>>& rows) const {
  for (const auto& r : rows)
    if (r.empty() || static_cast<int>(r.size()) > text_context())
      throw ModelError(ErrorKind::kInvalidArgument, "token row of " + std::to_string(r.size()) +
                                                        " ids: the text encoder takes 1 to " +
                                                        std::to_string(text_context()));
  return clip_->embed_texts(rows);
}

std::vector<std::vector<std::int32_t>> Pipeline::tokenize(const std::vector<std::string>& texts) const {
  const auto ctx = static_cast<std::size_t>(text_context());
  std::vector<std::vector<std::int32_t>> rows;
  rows.reserve(texts.size());
  for (const auto& t : texts) rows.push_back(tokenizer_.token_row(t, ctx));
  return rows;
}

Mat Pipeline::embed_texts(const std::vector<std::string>& texts) const {
  Mat out(static_cast<Eigen::Index>(texts.size()), clip_->config().embed_dim);
  // Captions of the version's own bank were embedded at load (or read from
  // bank.safetensors): their rows are reused; only the others are encoded.
  std::unordered_map<std::string_view, std::size_t> own;
  for (std::size_t i = 0; i < bank_.size(); ++i) own.emplace(bank_.caption(i), i);
  std::vector<std::size_t> todo;
  for (std::size_t i = 0; i < texts.size(); ++i) {
    const auto it = own.find(texts[i]);
    if (it != own.end()) out.row(static_cast<Eigen::Index>(i)) = bank_.embeddings().row(static_cast<Eigen::Index>(it->second));
    else todo.push_back(i);
  }
  // In chunks: bounded scratch memory for a long list.
  constexpr std::size_t kChunk = 32;
  for (std::size_t i = 0; i < todo.size(); i += kChunk) {
    const std::size_t n = std::min(kChunk, todo.size() - i);
    std::vector<std::string> part;
    part.reserve(n);
    for (std::size_t j = 0; j < n; ++j) part.push_back(texts[todo[i + j]]);
    const Mat e = clip_->embed_texts(tokenize(part));
    for (std::size_t j = 0; j < n; ++j) out.row(static_cast<Eigen::Index>(todo[i + j])) = e.row(static_cast<Eigen::Index>(j));
  }
  return out;
}

TextBank Pipeline::build_bank(const std::vector<std::string>& captions) const {
  TextBank b(clip_->config().embed_dim);
  b.add_all(captions, embed_texts(captions));
  return b;
}

Mat Pipeline::embed_images_preprocessed(const std::vector<float>& chw, int batch) const {
  return clip_->embed_images(chw, batch);
}

RowVec Pipeline::embed_image(const RgbImage& image) const {
  return clip_->embed_images(preprocess_rgb(image, preprocess_config()), 1).row(0);
}

RowVec Pipeline::embed_image(const std::uint8_t* bytes, std::size_t size) const {
  return clip_->embed_images(preprocess_image(bytes, size, preprocess_config()), 1).row(0);
}

PlanResult Pipeline::plan(const PlanRequest& req) const {
  const auto t0 = Clock::now();
  PlanResult r;
  // decode + preprocess
  auto t = Clock::now();
  if (req.image_embedding) {
    if (req.image_embedding->cols() != clip_->config().embed_dim)
      throw ModelError(ErrorKind::kInvalidArgument, "plan: image embedding width != embed_dim");
    r.image_embedding = *req.image_embedding;
  } else {
    std::vector<float> chw;
    if (req.image) {
      chw = preprocess_rgb(*req.image, preprocess_config());
    } else if (req.image_bytes && req.image_size > 0) {
      chw = preprocess_image(req.image_bytes, req.image_size, preprocess_config());
    } else {
      throw ModelError(ErrorKind::kInvalidArgument, "plan: no image");
    }
    r.timings.decode = ms_since(t0);
    t = Clock::now();
    r.image_embedding = clip_->embed_images(chw, 1).row(0);
    r.timings.image_encoder = ms_since(t);
  }
  // retrieve E_T: cosine top-1 in D_T
  t = Clock::now();
  const TextBank& bank = req.bank ? *req.bank : bank_;
  RowVec e_t = RowVec::Zero(clip_->config().embed_dim);
  const auto hits = bank.top_k(r.image_embedding, 1);
  if (!hits.empty()) {
    r.caption_index = hits[0].index;
    r.caption = bank.caption(static_cast<std::size_t>(hits[0].index));
    r.caption_similarity = hits[0].score;
    e_t = bank.embedding(static_cast<std::size_t>(hits[0].index));
  }
  if (config_.inputs.zero_text) e_t.setZero();
  r.timings.retrieve = ms_since(t);
  // TPN
  t = Clock::now();
  const PointCloud empty;
  const Mat bev = voxelize_bev({req.lidar ? req.lidar : &empty}, config_.tpn);
  const Mat goal = goal_features({req.goal});
  const TpnOutput out = tpn_.forward(r.image_embedding, bev, goal, 1, config_.inputs.tpn(), nullptr);
  r.timings.tpn = ms_since(t);
  // TSM
  t = Clock::now();
  const Mat scores = tsm_.forward(e_t, out.trajectories, nullptr);
  const int k = static_cast<int>(out.trajectories.size());
  const float mx = scores.maxCoeff();
  double z = 0;
  for (int j = 0; j < k; ++j) z += std::exp(scores(0, j) - mx);
  const int poses = config_.tpn.poses();
  for (int j = 0; j < k; ++j) {
    ScoredTrajectory st;
    for (int p = 0; p < poses; ++p)
      st.poses.push_back({out.trajectories[j](0, 3 * p), out.trajectories[j](0, 3 * p + 1),
                          out.trajectories[j](0, 3 * p + 2)});
    st.score = scores(0, j);
    st.probability = static_cast<float>(std::exp(scores(0, j) - mx) / z);
    if (st.score > scores(0, r.selected)) r.selected = j;
    r.trajectories.push_back(std::move(st));
  }
  r.timings.tsm = ms_since(t);
  // Goals as robots give them: no trajectory past the goal.
  const Goal target{req.goal[0], req.goal[1], req.goal[2], req.goal_has_phi};
  for (auto& st : r.trajectories) r.clamped = clamp_to_goal(st.poses, target, config_.goal) || r.clamped;
  r.goal = goal_report(target, config_.goal);
  // The shield (beyond the paper), on request: the best-scored trajectory that passes
  // no LiDAR point, or a stop.
  if (req.shield) {
    std::vector<std::vector<Pose3>> poses;
    std::vector<float> scores;
    for (const auto& st : r.trajectories) {
      poses.push_back(st.poses);
      scores.push_back(st.score);
    }
    r.shield = shield_select(poses, scores, r.selected, req.lidar ? *req.lidar : empty, config_.shield);
    if (!r.shield.stop) r.selected = r.shield.selected;
  }
  // NC
  if (r.shield.stop) {
    r.command = limit_velocity({0, 0}, req.v_now, req.omega_now, config_.controller);
  } else if (r.goal.mode != GoalMode::kTrack) {
    r.command = goal_command(r.goal, target, req.v_now, req.omega_now, config_.controller);
  } else {
    r.command = pid_follow(r.trajectories[r.selected].poses, config_.tpn.dt, {0, 0, 0}, 0.0, req.v_now,
                           req.omega_now, config_.controller, nullptr);
  }
  r.timings.total = ms_since(t0);
  return r;
}

void write_bank_cache(const std::filesystem::path& dir) {
  const auto p = Pipeline::load(dir);
  const auto& bank = p->bank();
  if (bank.empty()) return;
  Param e(std::vector<int64_t>{static_cast<int64_t>(bank.size()), bank.dim()});
  e.value = bank.embeddings();
  write_safetensors(dir / kBankCache, {{"embeddings", &e}},
                    {{"format", "pt"},
                     {kBankFingerprint, bank_fingerprint(*p, read_file(dir / "merges.txt"), bank.captions())}});
}

void write_child_version(const std::filesystem::path& parent, const std::filesystem::path& tmp,
                         const ParamList& replaced, const nlohmann::json& card) {
  std::filesystem::create_directories(tmp);
  for (const auto& e : std::filesystem::directory_iterator(parent)) {
    const auto name = e.path().filename().string();
    if (!e.is_regular_file() || name == "model.safetensors" || name == "card.json" || name == kBankCache) continue;
    write_file_synced(tmp / name, read_file(e.path()));
  }
  ParamList ps = replaced;
  const auto parent_file = SafetensorsFile::load(parent / "model.safetensors");
  std::vector<std::unique_ptr<Param>> kept;
  for (const auto& name : parent_file.names()) {
    if (find_param(ps, name)) continue;
    auto p = std::make_unique<Param>();
    parent_file.read_into(name, *p);
    ps.push_back({name, p.get()});
    kept.push_back(std::move(p));
  }
  write_file_synced(tmp / "model.safetensors", serialize_safetensors(ps, {{"format", "pt"}}));
  write_file_synced(tmp / "card.json", card.dump(2) + "\n");
  if (std::filesystem::exists(tmp / "bank.jsonl")) write_bank_cache(tmp);
  fsync_directory(tmp);
}

void write_model_version(const std::filesystem::path& dir, const ModelVersionFiles& f) {
  if (!f.clip || !f.tpn || !f.tsm) throw ModelError(ErrorKind::kInvalidArgument, "model version: missing parts");
  if (std::filesystem::exists(dir)) throw ModelError(ErrorKind::kConflict, dir.string() + ": already exists");
  std::random_device rd;
  std::ostringstream suffix;
  suffix << ".tmp-" << std::hex << rd();
  const std::filesystem::path tmp = dir.string() + suffix.str();
  std::filesystem::create_directories(tmp);
  ParamList ps = f.clip->parameters();
  f.tpn->parameters(ps);
  f.tsm->parameters(ps);
  write_file_synced(tmp / "model.safetensors", serialize_safetensors(ps, {{"format", "pt"}}));
  write_file_synced(tmp / "config.json", pipeline_config_json(f.clip->config(), f.config).dump(2) + "\n");
  write_file_synced(tmp / "merges.txt", format_merges(f.merges));
  write_file_synced(tmp / "card.json", f.card.dump(2) + "\n");
  std::string bank;
  for (const auto& c : f.bank_captions) bank += nlohmann::json{{"caption", c}}.dump() + "\n";
  write_file_synced(tmp / "bank.jsonl", bank);
  if (!f.bank_captions.empty()) write_bank_cache(tmp);
  fsync_directory(tmp);
  std::filesystem::rename(tmp, dir);
  fsync_directory(dir.parent_path());
}

}  // namespace olivia::model
