// Every table's typed operations, for the callers that use most of them. Prefer the
// one header a file needs (images.hpp, captions.hpp, jobs.hpp, models.hpp, bank.hpp,
// audit.hpp, tokens.hpp, idempotency.hpp, blobs.hpp).
#pragma once

#include "olivia/store/audit.hpp"
#include "olivia/store/bank.hpp"
#include "olivia/store/blobs.hpp"
#include "olivia/store/captions.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/idempotency.hpp"
#include "olivia/store/images.hpp"
#include "olivia/store/jobs.hpp"
#include "olivia/store/models.hpp"
#include "olivia/store/tokens.hpp"
