// The daemon's records on a real SQLite file: images, captions and revisions, jobs
// with leases, model versions, the text bank, blobs.
#include "olivia/store/records.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <type_traits>

#include "test_support.hpp"

namespace olivia::store {
namespace {

using olivia::test::TempDir;

std::string sha(char c) {
  return std::string(64, c);
}

NewImage image(char c) {
  NewImage n;
  n.sha256 = sha(c);
  n.mime = "image/png";
  n.width = 4;
  n.height = 3;
  n.bytes = 10;
  n.embedding = {1.0f, 0.0f};
  return n;
}

TEST(Records, ImagesDedupBySha256) {
  TempDir dir;
  Database db(dir / "olivia.db");
  auto [a, created_a] = db.write([](Writer& c) { return insert_image(c, image('a')); });
  auto [b, created_b] = db.write([](Writer& c) { return insert_image(c, image('a')); });
  EXPECT_TRUE(created_a);
  EXPECT_FALSE(created_b);
  EXPECT_EQ(a, b);
  db.read([&](Reader& c) {
    EXPECT_EQ(count_images(c, std::nullopt), 1);
    EXPECT_EQ(get_image(c, a)->status, ImageStatus::kBuffered);
    EXPECT_EQ(recent_image_embeddings(c, 5).at(0), (std::vector<float>{1.0f, 0.0f}));
  });
}

TEST(Records, CaptionsKeepRevisionsAndDriveImageStatus) {
  TempDir dir;
  Database db(dir / "olivia.db");
  const auto img = db.write([](Writer& c) { return insert_image(c, image('b')).first; });
  auto cap = db.write([&](Writer& c) {
    return insert_caption(c, img, "two people ahead", "veer right", "teacher:gpt-4o",
                          CaptionStatus::kPending, "teacher:gpt-4o");
  });
  EXPECT_EQ(cap.status, CaptionStatus::kPending);
  db.read([&](Reader& c) { EXPECT_EQ(get_image(c, img)->status, ImageStatus::kBuffered); });
  CaptionEdit accept;
  accept.status = CaptionStatus::kAccepted;
  auto after = db.write([&](Writer& c) { return update_caption(c, cap.id, accept, "alice"); });
  EXPECT_EQ(after.revision, 2);
  EXPECT_EQ(after.reviewer, std::optional<std::string>("alice"));
  db.read([&](Reader& c) { EXPECT_EQ(get_image(c, img)->status, ImageStatus::kCaptioned); });
  CaptionEdit edit;
  edit.long_text = "two people ahead, one with a cane";
  db.write([&](Writer& c) { update_caption(c, cap.id, edit, "bob"); });
  auto revs = db.read([&](Reader& c) { return caption_revisions(c, cap.id); });
  ASSERT_EQ(revs.size(), 3u);
  EXPECT_EQ(revs[0].long_text, "two people ahead");
  EXPECT_EQ(revs[0].status, CaptionStatus::kPending);
  EXPECT_EQ(revs[2].editor, "bob");
  auto batch = db.read([](Reader& c) { return captioned_batch(c, 10); });
  ASSERT_EQ(batch.size(), 1u);
  EXPECT_EQ(batch[0].long_text, "two people ahead, one with a cane");
  CaptionEdit reject;
  reject.status = CaptionStatus::kRejected;
  db.write([&](Writer& c) { update_caption(c, cap.id, reject, "bob"); });
  db.read([&](Reader& c) { EXPECT_EQ(get_image(c, img)->status, ImageStatus::kBuffered); });
  EXPECT_THROW(db.write([&](Writer& c) {
    insert_caption(c, 999, "x", "y", "operator:a", CaptionStatus::kAccepted, "a");
  }),
               StoreError);
}

TEST(Records, DeletingAnImageRemovesItsCaptionsAndBankRows) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    const auto img = insert_image(c, image('c')).first;
    const auto cap = insert_caption(c, img, "l", "s", "operator:a", CaptionStatus::kAccepted, "a");
    BankEntry e;
    e.caption_id = cap.id;
    e.text = "l";
    e.embedding = {1, 0};
    append_bank_entry(c, "v0001", e);
    EXPECT_TRUE(delete_image(c, img));
  });
  db.read([](Reader& c) {
    EXPECT_TRUE(list_captions(c, {}, {}).empty());
    EXPECT_EQ(bank_size(c, "v0001"), 0);
  });
}

TEST(Records, ListsPageByCursor) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    for (char ch : std::string("defgh")) insert_image(c, image(ch));
  });
  auto p1 = db.read([](Reader& c) { return list_images(c, {}, {2, std::nullopt}); });
  ASSERT_EQ(p1.size(), 2u);
  auto p2 = db.read([&](Reader& c) { return list_images(c, {}, {2, p1.back().id}); });
  ASSERT_EQ(p2.size(), 2u);
  EXPECT_GT(p2[0].id, p1[1].id);
}

TEST(Records, JobsLeaseHeartbeatCancelAndRecovery) {
  TempDir dir;
  Database db(dir / "olivia.db");
  const auto id = db.write([](Writer& c) { return enqueue_job(c, "llu_update", {{"x", 1}}); });
  EXPECT_TRUE(db.read([](Reader& c) { return job_pending(c, "llu_update"); }));
  auto job = db.write([](Writer& c) { return claim_next_job(c, "w1", 100.0, 30.0); });
  ASSERT_TRUE(job);
  EXPECT_EQ(job->id, id);
  EXPECT_EQ(job->state, JobState::kRunning);
  EXPECT_EQ(job->attempts, 1);
  EXPECT_TRUE(
      db.write([&](Writer& c) { return heartbeat_job(c, id, "w1", 110.0, 30.0, 0.5, 3, 1.25); }));
  EXPECT_FALSE(
      db.write([&](Writer& c) { return heartbeat_job(c, id, "w2", 110.0, 30.0, 0.5, 3, 1.25); }));
  // A lease still valid is not recovered by another owner; an expired one is requeued.
  EXPECT_EQ(db.write([](Writer& c) { return recover_jobs(c, "w2", 120.0, 2, false); }), 0);
  EXPECT_EQ(db.write([](Writer& c) { return recover_jobs(c, "w2", 200.0, 2, false); }), 1);
  EXPECT_EQ(db.read([&](Reader& c) { return get_job(c, id)->state; }), JobState::kQueued);
  // Second attempt expires too: failed, never left running.
  db.write([](Writer& c) { claim_next_job(c, "w1", 300.0, 30.0); });
  EXPECT_EQ(db.write([](Writer& c) { return recover_jobs(c, "w3", 0.0, 2, true); }), 1);
  auto failed = db.read([&](Reader& c) { return get_job(c, id); });
  EXPECT_EQ(failed->state, JobState::kFailed);
  EXPECT_TRUE(failed->error.has_value());

  const auto q =
      db.write([](Writer& c) { return enqueue_job(c, "rebuild_bank", nlohmann::json::object()); });
  EXPECT_EQ(db.write([&](Writer& c) { return request_cancel(c, q); }),
            std::optional<JobState>(JobState::kCancelled));
  const auto r = db.write([](Writer& c) {
    auto id2 = enqueue_job(c, "rebuild_bank", nlohmann::json::object());
    claim_next_job(c, "w1", 0.0, 30.0);
    return id2;
  });
  EXPECT_EQ(db.write([&](Writer& c) { return request_cancel(c, r); }),
            std::optional<JobState>(JobState::kRunning));
  EXPECT_TRUE(db.read([&](Reader& c) { return cancel_requested(c, r); }));
  EXPECT_THROW(db.write([](Writer& c) { enqueue_job(c, "bogus", {}); }), StoreError);
}

TEST(Records, OneActiveModelAndNextVersionNames) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    EXPECT_EQ(next_model_version(c), "v0001");
    insert_model(c, {"v0001", "models/v0001", std::nullopt, {{"seed", 1}}, true, ""});
    insert_model(c, {"v0002", "models/v0002", std::string("v0001"), {}, false, ""});
    EXPECT_EQ(next_model_version(c), "v0003");
    EXPECT_THROW(insert_model(c, {"v0002", "x", std::nullopt, {}, false, ""}), StoreError);
  });
  EXPECT_EQ(db.read([](Reader& c) { return active_model(c)->version; }), "v0001");
  db.write([](Writer& c) { set_active_model(c, "v0002"); });
  auto all = db.read([](Reader& c) { return list_models(c); });
  ASSERT_EQ(all.size(), 2u);
  EXPECT_FALSE(all[0].active);
  EXPECT_TRUE(all[1].active);
  EXPECT_EQ(all[1].parent, std::optional<std::string>("v0001"));
  EXPECT_THROW(db.write([](Writer& c) { set_active_model(c, "v0009"); }), StoreError);
}

TEST(Records, BankRowsRoundTripPerVersion) {
  TempDir dir;
  Database db(dir / "olivia.db");
  std::vector<BankEntry> rows = {{0, std::nullopt, "seed one", {0.6f, 0.8f}},
                                 {0, std::nullopt, "seed two", {1, 0}}};
  db.write([&](Writer& c) {
    replace_bank(c, "v0001", rows);
    replace_bank(c, "v0002", {rows[0]});
  });
  auto back = db.read([](Reader& c) { return load_bank(c, "v0001"); });
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].text, "seed one");
  EXPECT_EQ(back[0].embedding, (std::vector<float>{0.6f, 0.8f}));
  EXPECT_FALSE(back[0].caption_id);
  EXPECT_EQ(db.read([](Reader& c) { return bank_size(c, "v0002"); }), 1);
}

TEST(Records, BlobsAreWrittenOnceAndPathsAreValidated) {
  TempDir dir;
  BlobStore blobs(dir / "blobs");
  const auto s = sha('e');
  blobs.put(s, "hello");
  EXPECT_TRUE(blobs.exists(s));
  EXPECT_EQ(blobs.get(s), "hello");
  EXPECT_EQ(blobs.path_for(s), dir / "blobs" / "ee" / s);
  for (const auto& e : std::filesystem::directory_iterator(blobs.path_for(s).parent_path())) {
    EXPECT_EQ(e.path(), blobs.path_for(s)) << "a temporary file was left: " << e.path();
  }
  EXPECT_THROW(blobs.path_for("../../etc/passwd"), StoreError);
  EXPECT_THROW(blobs.path_for(std::string(64, 'G')), StoreError);
  blobs.remove(s);
  EXPECT_THROW(blobs.get(s), StoreError);
}

TEST(Records, AuditEntriesAreAppendOnlyRows) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    audit(c, "alice", "caption.accept", "caption:1", {{"revision", 2}});
    audit(c, "bob", "model.activate", "model:v0002");
  });
  auto rows = db.read([](Reader& c) { return list_audit(c, {10, std::nullopt}); });
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].actor, "alice");
  EXPECT_EQ(rows[0].detail["revision"], 2);
  EXPECT_EQ(rows[1].action, "model.activate");
}

// A write cannot be asked of a read transaction: the types say so at compile time.
static_assert(!std::is_convertible_v<Reader&, Writer&>);
static_assert(std::is_convertible_v<Writer&, Reader&>);
static_assert(!std::is_invocable_v<decltype(&set_active_model), Reader&, const std::string&>);

TEST(Records, StatesRoundTripThroughTheirNamesAndUnknownNamesAreRefused) {
  for (auto s : {ImageStatus::kBuffered, ImageStatus::kCaptioned, ImageStatus::kTrained,
                 ImageStatus::kRejected}) {
    EXPECT_EQ(parse_image_status(to_string(s)), s);
    EXPECT_EQ(nlohmann::json(s), to_string(s));
  }
  for (auto s : {CaptionStatus::kPending, CaptionStatus::kAccepted, CaptionStatus::kRejected}) {
    EXPECT_EQ(parse_caption_status(to_string(s)), s);
  }
  for (auto s : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed,
                 JobState::kCancelled}) {
    EXPECT_EQ(parse_job_state(to_string(s)), s);
    EXPECT_EQ(nlohmann::json(s), to_string(s));
  }
  EXPECT_FALSE(parse_image_status("Buffered"));
  EXPECT_FALSE(parse_caption_status(""));
  EXPECT_FALSE(parse_job_state("done"));
}

TEST(Records, TeacherWorkListsImagesWithoutALiveCaption) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    const auto a = insert_image(c, image('1')).first;
    const auto b = insert_image(c, image('2')).first;
    insert_image(c, image('3'));
    insert_caption(c, a, "l", "s", "teacher:vlm", CaptionStatus::kPending, "teacher:vlm");
    const auto rejected =
        insert_caption(c, b, "l", "s", "teacher:vlm", CaptionStatus::kPending, "teacher:vlm");
    CaptionEdit e;
    e.status = CaptionStatus::kRejected;
    update_caption(c, rejected.id, e, "alice");
  });
  db.read([](Reader& c) {
    EXPECT_EQ(uncaptioned_images(c, 10), (std::vector<std::int64_t>{2, 3}));
    EXPECT_EQ(uncaptioned_images(c, 1), (std::vector<std::int64_t>{2}));
    EXPECT_TRUE(has_live_caption_from(c, 1, "teacher:vlm"));
    EXPECT_FALSE(has_live_caption_from(c, 1, "teacher:other"));
    EXPECT_FALSE(has_live_caption_from(c, 2, "teacher:vlm"));
  });
}

TEST(Records, TrainingPairsByImageStatusUseTheNewestAcceptedCaption) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    for (char ch : std::string("pqr")) {
      const auto id = insert_image(c, image(ch)).first;
      insert_caption(c, id, std::string("old ") + ch, "s", "operator:a", CaptionStatus::kAccepted,
                     "a");
      insert_caption(c, id, std::string("new ") + ch, "s", "operator:a", CaptionStatus::kAccepted,
                     "a");
    }
    set_image_status(c, 2, ImageStatus::kTrained);
  });
  db.read([](Reader& c) {
    const auto trained = training_pairs_with_status(c, {ImageStatus::kTrained});
    ASSERT_EQ(trained.size(), 1u);
    EXPECT_EQ(trained[0].image_id, 2);
    EXPECT_EQ(trained[0].long_text, "new q");
    const auto both =
        training_pairs_with_status(c, {ImageStatus::kCaptioned, ImageStatus::kTrained});
    ASSERT_EQ(both.size(), 3u);
    EXPECT_EQ(both[0].image_id, 1);
    EXPECT_EQ(both[2].image_id, 3);
    EXPECT_TRUE(training_pairs_with_status(c, {}).empty());
    EXPECT_EQ(count_images(c, ImageStatus::kCaptioned), 2);
    EXPECT_EQ(count_images(c), 3);
  });
}

TEST(Records, JobCountsAndTheLatestJobOfAKind) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    enqueue_job(c, "llu_update", {{"n", 1}});
    const auto second = enqueue_job(c, "llu_update", {{"n", 2}});
    enqueue_job(c, "rebuild_bank", nlohmann::json::object());
    finish_job(c, second, JobState::kFailed, nlohmann::json::object(), std::string("gate"));
    EXPECT_THROW(finish_job(c, second, JobState::kRunning, nlohmann::json::object(), std::nullopt),
                 StoreError);
  });
  db.read([](Reader& c) {
    const auto last = latest_job(c, "llu_update");
    ASSERT_TRUE(last);
    EXPECT_EQ(last->params["n"], 2);
    EXPECT_EQ(last->state, JobState::kFailed);
    EXPECT_FALSE(latest_job(c, "train"));
    auto counts = count_jobs_by_state(c);
    std::sort(counts.begin(), counts.end());
    EXPECT_EQ(counts, (std::vector<std::pair<JobState, std::int64_t>>{{JobState::kQueued, 2},
                                                                      {JobState::kFailed, 1}}));
  });
}

TEST(Records, BankSeedsOfTheNewestBankAndPerVersionRemoval) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    const auto img = insert_image(c, image('s')).first;
    const auto cap = insert_caption(c, img, "l", "s", "operator:a", CaptionStatus::kAccepted, "a");
    replace_bank(c, "v0001", {{0, std::nullopt, "old seed", {1, 0}}});
    replace_bank(c, "v0002",
                 {{0, std::nullopt, "seed b", {1, 0}},
                  {0, std::nullopt, "seed a", {0, 1}},
                  {0, cap.id, "l", {1, 0}}});
    append_bank_entry(c, "v0001", {0, cap.id, "l", {1, 0}});
    remove_bank_caption(c, cap.id, "v0002");
  });
  db.read([](Reader& c) {
    EXPECT_EQ(latest_bank_seeds(c), (std::vector<std::string>{"seed b", "seed a"}));
    EXPECT_EQ(bank_size(c, "v0002"), 2);
    EXPECT_EQ(bank_size(c, "v0001"), 2);
  });
}

TEST(Records, LastAuditIdFollowsTheLog) {
  TempDir dir;
  Database db(dir / "olivia.db");
  EXPECT_EQ(db.read([](Reader& c) { return last_audit_id(c); }), 0);
  db.write([](Writer& c) {
    audit(c, "alice", "a", "x");
    audit(c, "alice", "b", "y");
  });
  EXPECT_EQ(db.read([](Reader& c) { return last_audit_id(c); }), 2);
}

TEST(Records, IdempotencyKeysReserveRecordReleaseAndExpire) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Writer& c) {
    reserve_idempotency_key(c, "alice", "k1", "fp1", 100.0, 2);
    reserve_idempotency_key(c, "alice", "k2", "fp2", 101.0, 2);
    record_idempotent_answer(c, "alice", "k2", 201, "application/json", R"([["ETag","x"]])",
                             std::string("{}\0b", 4));
  });
  db.read([](Reader& c) {
    const auto k1 = find_idempotency_key(c, "alice", "k1");
    ASSERT_TRUE(k1);
    EXPECT_EQ(k1->status, 0);
    EXPECT_EQ(k1->fingerprint, "fp1");
    const auto k2 = find_idempotency_key(c, "alice", "k2");
    ASSERT_TRUE(k2);
    EXPECT_EQ(k2->status, 201);
    EXPECT_EQ(k2->body, std::string("{}\0b", 4));
    EXPECT_EQ(k2->headers_json, R"([["ETag","x"]])");
    EXPECT_FALSE(find_idempotency_key(c, "bob", "k1"));
  });
  db.write([](Writer& c) {
    reserve_idempotency_key(c, "alice", "k3", "fp3", 102.0, 2);  // keeps the newest 2: k1 goes
    release_idempotency_key(c, "alice", "k2");                   // a kept answer stays
  });
  db.read([](Reader& c) {
    EXPECT_FALSE(find_idempotency_key(c, "alice", "k1"));
    EXPECT_TRUE(find_idempotency_key(c, "alice", "k2"));
  });
  EXPECT_EQ(db.write([](Writer& c) { return forget_reservations(c); }), 1);  // k3
  db.write([](Writer& c) { expire_idempotency_keys(c, 200.0); });
  EXPECT_FALSE(db.read([](Reader& c) { return find_idempotency_key(c, "alice", "k2"); }));
}

}  // namespace
}  // namespace olivia::store
