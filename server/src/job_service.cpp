// JobService: the job queue, its handlers and the automatic llu_update trigger.
#include "olivia/server/job_service.hpp"

#include <set>

#include "olivia/server/log.hpp"
#include "olivia/store/audit.hpp"
#include "olivia/store/captions.hpp"
#include "olivia/store/images.hpp"

namespace olivia::server {

JobService::JobService(const ServerConfig& config, store::Database& db, const store::BlobStore& blobs,
                       ModelService& models, TeacherJob* teacher)
    : config_(config), db_(db), blobs_(blobs), models_(models), teacher_(teacher),
      runner_(db, config.job_lease_seconds, 2) {
  runner_.add_handler("rebuild_bank", [this](JobContext& ctx) { return run_rebuild_bank(ctx); });
  runner_.add_handler("llu_update", [this](JobContext& ctx) { return run_llu_update(ctx); });
  runner_.add_handler("train", [this](JobContext& ctx) { return run_train(ctx); });
  // Registered with or without a teacher: a teacher_run job queued by an earlier run
  // that had one fails with a reason instead of an unknown kind.
  runner_.add_handler("teacher_run", [this](JobContext& ctx) {
    if (!teacher_) {
      throw Error(ErrorKind::kConflict, "no teacher is configured (--teacher-url): this daemon cannot run teacher_run jobs");
    }
    return teacher_->run(ctx);
  });
}

void JobService::start() { runner_.start(); }
void JobService::stop() { runner_.stop(); }

store::JobRecord JobService::create(const std::string& kind, nlohmann::json params, const std::string& actor) {
  if (!store::valid_job_kind(kind)) {
    throw Error(ErrorKind::kInvalidArgument, "kind: expected llu_update, rebuild_bank, train or teacher_run");
  }
  if (kind == "teacher_run") {
    if (!teacher_) {
      throw Error(ErrorKind::kConflict, "no teacher is configured (--teacher-url); operators caption instead");
    }
    params = teacher_run_params(db_, params, config_.llu_batch);
  }
  auto job = db_.write([&](store::Writer& c) {
    // One job of a kind at a time: a second would redo the same work (500 rebuilds
    // queued in 0.2 s were seen).
    if (store::job_pending(c, kind)) {
      throw Error(ErrorKind::kConflict, "a " + kind + " job is already queued or running");
    }
    const auto id = store::enqueue_job(c, kind, params);
    nlohmann::json detail = {{"kind", kind}};
    if (kind == "teacher_run") {
      detail["images"] = params["image_ids"].size();
      detail["source"] = teacher_->teacher().source();
    }
    store::audit(c, actor, "job.create", "job:" + std::to_string(id), detail);
    return *store::get_job(c, id);
  });
  runner_.wake();
  return job;
}

std::vector<store::JobRecord> JobService::list(const store::JobFilter& filter, const store::Page& page) const {
  return db_.read([&](store::Reader& c) { return store::list_jobs(c, filter, page); });
}

std::optional<store::JobRecord> JobService::get(std::int64_t id) const {
  return db_.read([&](store::Reader& c) { return store::get_job(c, id); });
}

std::pair<store::JobRecord, bool> JobService::cancel(std::int64_t id, const std::string& actor) {
  const auto state = db_.write([&](store::Writer& c) {
    auto before = store::get_job(c, id);
    if (!before) throw Error(ErrorKind::kNotFound, "job " + std::to_string(id) + " does not exist");
    if (before->finished())
      throw Error(ErrorKind::kConflict, "job " + std::to_string(id) + " already " + store::to_string(before->state));
    auto s = store::request_cancel(c, id);
    store::audit(c, actor, "job.cancel", "job:" + std::to_string(id), {{"state", before->state}});
    return *s;
  });
  auto job = get(id);
  if (!job) throw Error(ErrorKind::kNotFound, "job " + std::to_string(id) + " does not exist");
  return {*job, state == store::JobState::kCancelled};
}

std::optional<std::int64_t> JobService::maybe_queue_llu(const std::string& actor) {
  std::optional<std::int64_t> id;
  try {
    id = db_.write([&](store::Writer& c) -> std::optional<std::int64_t> {
      if (store::job_pending(c, "llu_update")) return std::nullopt;
      if (store::count_images(c, store::ImageStatus::kCaptioned) < config_.llu_batch) return std::nullopt;
      // When the latest llu_update failed (its quality gate, say), its batch is left out
      // until that changes: the next update waits for |B| other captioned images instead
      // of retrying the same batch forever. The left-out images stay captioned and join
      // a later batch once an update succeeds.
      std::set<std::int64_t> left_out;
      if (const auto last = store::latest_job(c, "llu_update"); last && last->state == store::JobState::kFailed) {
        const auto& p = last->params;
        if (p.is_object() && p.contains("image_ids") && p["image_ids"].is_array()) {
          for (const auto& v : p["image_ids"])
            if (v.is_number_integer()) left_out.insert(v.get<std::int64_t>());
        }
      }
      auto candidates = store::captioned_batch(c, config_.llu_batch + static_cast<int>(left_out.size()));
      std::vector<store::TrainingPair> batch;
      for (auto& p : candidates) {
        if (static_cast<int>(batch.size()) == config_.llu_batch) break;
        if (!left_out.count(p.image_id)) batch.push_back(std::move(p));
      }
      if (static_cast<int>(batch.size()) < config_.llu_batch) return std::nullopt;
      nlohmann::json ids = nlohmann::json::array();
      for (const auto& p : batch) ids.push_back(p.image_id);
      const auto job = store::enqueue_job(c, "llu_update", {{"image_ids", ids}, {"trigger", "buffer"}});
      store::audit(c, actor, "job.create", "job:" + std::to_string(job), {{"kind", "llu_update"}, {"images", ids.size()}});
      return job;
    });
  } catch (const std::exception& e) {
    log_warn("could not queue llu_update", {{"detail", e.what()}});
  }
  if (id) {
    log_info("llu_update queued", {{"job", *id}, {"batch", config_.llu_batch}});
    runner_.wake();
  }
  return id;
}

}  // namespace olivia::server
