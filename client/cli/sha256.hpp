// SHA-256 digests for `olivia train` (the data set hashes in a model card), with
// OpenSSL's EVP interface: the libcrypto the daemon uses (server/src/auth.cpp) and that
// cpp-httplib already brings into the olivia binary.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace olivia::cli {

// Lower-case hex, 64 characters.
std::string sha256_hex(std::string_view bytes);
// The digest of a file's bytes, read in blocks; throws olivia::Error (kIo) when it
// cannot be read.
std::string file_sha256_hex(const std::filesystem::path& path);

}  // namespace olivia::cli
