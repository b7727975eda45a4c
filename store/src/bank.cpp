// Table `bank_entries`.
#include "olivia/store/bank.hpp"

#include "sql.hpp"

namespace olivia::store {

// ---- text bank --------------------------------------------------------------------

void replace_bank(Writer& w, const std::string& model_version,
                  const std::vector<BankEntry>& entries) {
  sql(w).prepare("DELETE FROM bank_entries WHERE model_version = ?1").bind(1, model_version).run();
  for (const auto& e : entries) append_bank_entry(w, model_version, e);
}

std::int64_t append_bank_entry(Writer& w, const std::string& model_version, const BankEntry& e) {
  Connection& c = sql(w);
  auto blob = floats_to_blob(e.embedding);
  auto st = c.prepare(
      "INSERT INTO bank_entries(model_version, caption_id, text, embedding) VALUES (?1, ?2, ?3, "
      "?4)");
  st.bind(1, model_version)
      .bind(2, e.caption_id)
      .bind(3, e.text)
      .bind_blob(4, blob.data(), blob.size());
  st.run();
  return c.last_insert_rowid();
}

std::vector<BankEntry> load_bank(Reader& r, const std::string& model_version) {
  auto st = sql(r).prepare(
      "SELECT id, caption_id, text, embedding FROM bank_entries WHERE model_version = ?1 ORDER BY "
      "id");
  st.bind(1, model_version);
  std::vector<BankEntry> out;
  while (st.step())
    out.push_back(
        {st.col_int(0), st.col_opt_int(1), st.col_text(2), blob_to_floats(st.col_blob(3))});
  return out;
}

std::int64_t bank_size(Reader& r, const std::string& model_version) {
  auto st = sql(r).prepare("SELECT COUNT(*) FROM bank_entries WHERE model_version = ?1");
  st.bind(1, model_version);
  st.step();
  return st.col_int(0);
}

void remove_bank_caption(Writer& w, std::int64_t caption_id) {
  sql(w).prepare("DELETE FROM bank_entries WHERE caption_id = ?1").bind(1, caption_id).run();
}

void remove_bank_caption(Writer& w, std::int64_t caption_id, const std::string& model_version) {
  sql(w)
      .prepare("DELETE FROM bank_entries WHERE caption_id = ?1 AND model_version = ?2")
      .bind(1, caption_id)
      .bind(2, model_version)
      .run();
}

std::vector<std::string> latest_bank_seeds(Reader& r) {
  auto st = sql(r).prepare(
      "SELECT text FROM bank_entries WHERE caption_id IS NULL AND model_version = "
      "(SELECT model_version FROM bank_entries WHERE caption_id IS NULL ORDER BY id DESC LIMIT 1) "
      "ORDER BY id");
  std::vector<std::string> out;
  while (st.step()) out.push_back(st.col_text(0));
  return out;
}

}  // namespace olivia::store
