// One served model version: its model::Pipeline (encoders, tokenizer, TPN, TSM, NC;
// the only facade over a version directory, model/pipeline.hpp) and the text bank D_T
// the daemon retrieves from (a model::TextBank whose rows carry their bank_entries and
// captions ids). A ServingModel is immutable once published; the daemon swaps a
// shared_ptr to it (ModelSlot), so in-flight plans finish on the model they began on.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "olivia/model/error.hpp"
#include "olivia/model/text_bank.hpp"

namespace olivia::model {
class ClipModel;
class Pipeline;
struct PlanResult;
}  // namespace olivia::model

namespace olivia::server {

struct ServingModel {
  std::string version;
  std::filesystem::path dir;
  std::shared_ptr<const model::Pipeline> pipeline;
  std::shared_ptr<const model::TextBank> bank;  // D_T of this version, embedded with its F_T

  const nlohmann::json& card() const;  // the pipeline's card.json
  int embed_dim() const;
  int image_size() const;  // the side images are resized to (uploads must be at least this)
  // A copy of this model with another bank (the bank grows; the model does not change).
  std::shared_ptr<const ServingModel> with_bank(std::shared_ptr<const model::TextBank> b) const;
};

// True when every number a plan answer carries (poses, scores, the command, the
// embedding, the similarity) is finite. A plan answer never carries a NaN or an infinity.
bool plan_finite(const model::PlanResult& r);

// Plans once on a fixed synthetic scene (a grey frame, a ring of LiDAR points, a goal
// 2 m ahead) and throws Error(kCorrupt) unless the answer is finite and has
// trajectories. Every version passes it before it loads or activates.
void smoke_plan(const ServingModel& m);

// Loads a model version directory (model::Pipeline::load: each file read once);
// throws olivia::Error naming what is missing. The bank is left empty (the daemon
// attaches the stored or rebuilt one).
std::shared_ptr<const ServingModel> load_serving_model(const std::filesystem::path& dir,
                                                       const std::string& version);

// Reads the seed captions of --bank-seed: a version's bank.jsonl ({"caption"} or
// {"long"} a line), a dataset manifest.jsonl ({"caption_long", "split"}: train lines
// only) or a text file with one caption a line.
std::vector<std::string> read_seed_captions(const std::filesystem::path& file);
// The randomised subset of paper V.1: a seeded shuffle, the first n.
std::vector<std::string> random_subset(std::vector<std::string> captions, std::size_t n, std::uint64_t seed);

}  // namespace olivia::server
