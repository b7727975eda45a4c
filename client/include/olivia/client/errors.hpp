// Typed errors of olivia::client. Every failed call throws a ClientError subclass
// chosen from the API error type (API.md: "Errors, always"), so callers catch what
// they can handle: NotFoundError for a missing caption, OverloadedError after the
// retries ran out, UnreachableError when no server answered.
#pragma once

#include <string>

#include "olivia/client/client.hpp"

namespace olivia::client {

// 400 invalid_request
class InvalidRequestError : public ClientError { public: using ClientError::ClientError; };
// 401 unauthorized: no token or an unknown one
class UnauthorizedError : public ClientError { public: using ClientError::ClientError; };
// 403 forbidden: the token's role is too low for the route
class ForbiddenError : public ClientError { public: using ClientError::ClientError; };
// 404 not_found
class NotFoundError : public ClientError { public: using ClientError::ClientError; };
// 405 method_not_allowed
class MethodNotAllowedError : public ClientError { public: using ClientError::ClientError; };
// 409 conflict
class ConflictError : public ClientError { public: using ClientError::ClientError; };
// 413 payload_too_large
class PayloadTooLargeError : public ClientError { public: using ClientError::ClientError; };
// 415 unsupported_media_type
class UnsupportedMediaTypeError : public ClientError { public: using ClientError::ClientError; };
// 429 or 503 overloaded (after the client's retries), or 503 while loading or draining
class OverloadedError : public ClientError { public: using ClientError::ClientError; };
// 5xx other than 503: the server failed
class ServerError : public ClientError { public: using ClientError::ClientError; };
// status 0: connection refused, DNS, timeout; no HTTP answer at all
class UnreachableError : public ClientError { public: using ClientError::ClientError; };
// a 2xx answer that does not have the documented shape
class BadResponseError : public ClientError { public: using ClientError::ClientError; };

// Throws the subclass that matches status and type.
[[noreturn]] void throw_client_error(int status, const std::string& type, const std::string& message);

}  // namespace olivia::client
