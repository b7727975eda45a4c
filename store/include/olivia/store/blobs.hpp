// Image blobs as files under <data>/blobs/<sha[0:2]>/<sha>, written to a temporary
// name, fsynced and renamed. SQLite holds only metadata, so the database stays small,
// WAL checkpoints stay cheap and a blob is written once whatever number of rows refer
// to it (dedup by sha256). A row is inserted only after its blob is durable; a blob
// without a row (a crash in between) is harmless and is reused by the next upload of
// the same bytes.
#pragma once

#include <filesystem>
#include <string>

namespace olivia::store {

class BlobStore {
 public:
  explicit BlobStore(std::filesystem::path root);
  // Writes bytes under their sha256 (hex, 64 lower-case digits) unless present.
  void put(const std::string& sha256, const std::string& bytes) const;
  std::string get(const std::string& sha256) const;  // kNotFound when missing
  bool exists(const std::string& sha256) const;
  void remove(const std::string& sha256) const;                     // no error when missing
  std::filesystem::path path_for(const std::string& sha256) const;  // throws on a bad sha
  // "" when a file can be created (and removed) under the root now, else why not. A
  // real write, since permission bits say nothing for root or a read-only mount.
  std::string probe_writable() const;

 private:
  std::filesystem::path root_;
};

}  // namespace olivia::store
