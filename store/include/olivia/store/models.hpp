// Table `models`: model versions (directory, parent, card) and the one active flag.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "olivia/store/database.hpp"

namespace olivia::store {

struct ModelRecord {
  std::string version, dir;
  std::optional<std::string> parent;
  nlohmann::json card;
  bool active = false;
  std::string created_at;
  nlohmann::json to_json() const;
};

void insert_model(Writer& w, const ModelRecord& m);  // kConflict when the version exists
std::optional<ModelRecord> get_model(Reader& r, const std::string& version);
std::vector<ModelRecord> list_models(Reader& r);
std::optional<ModelRecord> active_model(Reader& r);
void set_active_model(Writer& w, const std::string& version);  // kNotFound when unknown
// The next free "vNNNN" name.
std::string next_model_version(Reader& r);

}  // namespace olivia::store
