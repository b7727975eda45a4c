// The errors of olivia_model. The base (olivia::Error, ErrorKind, IoError,
// error_kind_name) lives in olivia_base; it is included here so that every file that
// includes this header keeps seeing it.
#pragma once

#include "olivia/base/error.hpp"

namespace olivia::model {

// Errors of olivia_model: weights, tokenizer, preprocessing, shapes.
class ModelError : public Error {
 public:
  using Error::Error;
};

}  // namespace olivia::model
