// Shared helpers for the test suite.
#pragma once

#include <filesystem>
#include <string>

namespace olivia::test {

// A fresh empty directory under the system temp dir, removed when the object dies.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "olivia-test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

std::string read_file(const std::filesystem::path& p);
void write_file(const std::filesystem::path& p, const std::string& bytes);

// The repository root and the build directory, as configured by CMake.
std::filesystem::path source_dir();
std::filesystem::path binary_dir();

}  // namespace olivia::test
