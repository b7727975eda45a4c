// multipart/form-data bodies (RFC 7578 over RFC 2046), split by the daemon itself.
//
// cpp-httplib 0.11's reader refuses a body whose close delimiter is not followed by
// CRLF, which RFC 2046 allows (the epilogue is optional) and Node 18's fetch sends.
// The HTTP layer therefore reads multipart bodies raw and splits them here: the
// preamble and epilogue are ignored, transport padding after a delimiter is allowed,
// and anything else malformed is refused with a message naming what was wrong.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "olivia/server/http_types.hpp"

namespace olivia::server {

struct MultipartLimits {
  std::size_t max_parts = 256;
  std::size_t max_part_header_bytes = 8192;  // each part's header block
};

// The boundary parameter of a multipart/form-data Content-Type (quoted or not), or
// nullopt when it is missing or not 1 to 70 characters (RFC 2046 5.1.1).
std::optional<std::string> multipart_boundary(std::string_view content_type);

// Splits `body` into its parts. Throws HttpError(kInvalidArgument) with the reason.
std::vector<FormPart> parse_multipart(std::string_view body, std::string_view boundary,
                                      const MultipartLimits& limits = {});

}  // namespace olivia::server
