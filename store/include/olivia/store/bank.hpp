// Table `bank_entries`: the text bank D_T, one row per caption per model version.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

struct BankEntry {
  std::int64_t id = 0;
  std::optional<std::int64_t> caption_id;  // nullopt: a seed caption
  std::string text;
  std::vector<float> embedding;  // L2-normalised E_T
};
// Replaces every entry of `model_version` with `entries` (ids assigned).
void replace_bank(Writer& w, const std::string& model_version,
                  const std::vector<BankEntry>& entries);
std::int64_t append_bank_entry(Writer& w, const std::string& model_version, const BankEntry& e);
std::vector<BankEntry> load_bank(Reader& r, const std::string& model_version);
std::int64_t bank_size(Reader& r, const std::string& model_version);
void remove_bank_caption(Writer& w, std::int64_t caption_id);  // every version
void remove_bank_caption(Writer& w, std::int64_t caption_id, const std::string& model_version);
// The seed captions (no caption id) of the newest bank that has any, in bank order:
// what a new bank keeps so that D_T keeps its subset across versions.
std::vector<std::string> latest_bank_seeds(Reader& r);

}  // namespace olivia::store
