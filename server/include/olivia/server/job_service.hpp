// The job service: the daemon's background jobs (rebuild_bank, llu_update and train,
// job_*.cpp; teacher_run, teacher.cpp), their queue in the store (one job of a kind
// queued or running at a time), and the automatic llu_update trigger. The jobs run on
// the JobRunner's one niced thread (jobs.hpp); what they change in the served model
// goes through the ModelService.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "olivia/server/config.hpp"
#include "olivia/server/jobs.hpp"
#include "olivia/server/model_service.hpp"
#include "olivia/server/teacher.hpp"
#include "olivia/store/blobs.hpp"
#include "olivia/store/database.hpp"
#include "olivia/store/jobs.hpp"

namespace olivia::server {

class JobService {
 public:
  // `teacher` may be null (no --teacher-url): teacher_run jobs then fail with a reason.
  JobService(const ServerConfig& config, store::Database& db, const store::BlobStore& blobs, ModelService& models,
             TeacherJob* teacher);
  JobService(const JobService&) = delete;
  JobService& operator=(const JobService&) = delete;

  void start();  // recovers jobs an earlier process left running, then runs the queue
  void stop();
  bool has_teacher() const { return teacher_ != nullptr; }

  // Queues a job of `kind` (store::valid_job_kind) with `params`, audited as `actor`,
  // and wakes the runner. A teacher_run's images are chosen now (teacher_run_params).
  // Error(kConflict) while a job of that kind is queued or running, or for a teacher_run
  // without a teacher.
  store::JobRecord create(const std::string& kind, nlohmann::json params, const std::string& actor);
  std::vector<store::JobRecord> list(const store::JobFilter& filter, const store::Page& page) const;
  std::optional<store::JobRecord> get(std::int64_t id) const;
  // Asks a job to stop: the job as it is then, and whether it is cancelled already
  // (a queued one) or only asked (a running one stops at its next step).
  // Error(kNotFound), or kConflict for a finished job.
  std::pair<store::JobRecord, bool> cancel(std::int64_t id, const std::string& actor);
  // Queues an llu_update when --llu-batch captioned images wait and none is pending.
  std::optional<std::int64_t> maybe_queue_llu(const std::string& actor);

 private:
  // Job bodies, one file each (job_rebuild_bank.cpp, job_llu_update.cpp, job_train.cpp).
  nlohmann::json run_rebuild_bank(JobContext& ctx);
  nlohmann::json run_llu_update(JobContext& ctx);
  nlohmann::json run_train(JobContext& ctx);

  const ServerConfig& config_;
  store::Database& db_;
  const store::BlobStore& blobs_;
  ModelService& models_;
  TeacherJob* teacher_;
  JobRunner runner_;
};

}  // namespace olivia::server
