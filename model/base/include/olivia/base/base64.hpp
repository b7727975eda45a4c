// Base64 (RFC 4648) for image and LiDAR bytes in JSON bodies. Callers add their own
// error messages: the server names the field in its 400, the client throws its
// InvalidRequestError.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace olivia {

// The standard alphabet, padded with '='.
std::string base64_encode(std::string_view bytes);

// Decodes what encoders write: the standard or the URL-safe alphabet ('-' and '_'),
// padded or not, wrapped (spaces, tabs, CR and LF anywhere are skipped). Refused
// (nullopt): a byte outside both alphabets, anything but whitespace after a '=', more
// than two '=', and a single character left over at the end (6 bits, not a byte).
// On refusal `*bad_offset`, when given, is the offset of the offending byte, or
// text.size() when the text ends badly (a dangling character, too much padding).
std::optional<std::string> base64_decode(std::string_view text, std::size_t* bad_offset = nullptr);

}  // namespace olivia
