// SHA-256 digests (FIPS 180-4) through OpenSSL's libcrypto: image blob keys, API token
// hashes, the data set hashes `olivia train` writes into a model card.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace olivia {

// Lower-case hex, 64 characters.
std::string sha256_hex(std::string_view bytes);
// The digest of a file's bytes, read in 64 KiB blocks (a data set's archive need not fit
// in memory); throws IoError when the file cannot be opened or read.
std::string file_sha256_hex(const std::filesystem::path& path);

}  // namespace olivia
