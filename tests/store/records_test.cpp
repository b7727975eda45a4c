// The daemon's records on a real SQLite file: images, captions and revisions, jobs
// with leases, model versions, the text bank, blobs.
#include "olivia/store/records.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

namespace olivia::store {
namespace {

using olivia::test::TempDir;

std::string sha(char c) { return std::string(64, c); }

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
  auto [a, created_a] = db.write([](Connection& c) { return insert_image(c, image('a')); });
  auto [b, created_b] = db.write([](Connection& c) { return insert_image(c, image('a')); });
  EXPECT_TRUE(created_a);
  EXPECT_FALSE(created_b);
  EXPECT_EQ(a, b);
  db.read([&](Connection& c) {
    EXPECT_EQ(count_images(c, std::nullopt), 1);
    EXPECT_EQ(get_image(c, a)->status, "buffered");
    EXPECT_EQ(recent_image_embeddings(c, 5).at(0), (std::vector<float>{1.0f, 0.0f}));
  });
}

TEST(Records, CaptionsKeepRevisionsAndDriveImageStatus) {
  TempDir dir;
  Database db(dir / "olivia.db");
  const auto img = db.write([](Connection& c) { return insert_image(c, image('b')).first; });
  auto cap = db.write([&](Connection& c) {
    return insert_caption(c, img, "two people ahead", "veer right", "teacher:gpt-4o", "pending", "teacher:gpt-4o");
  });
  EXPECT_EQ(cap.status, "pending");
  db.read([&](Connection& c) { EXPECT_EQ(get_image(c, img)->status, "buffered"); });
  CaptionEdit accept;
  accept.status = "accepted";
  auto after = db.write([&](Connection& c) { return update_caption(c, cap.id, accept, "alice"); });
  EXPECT_EQ(after.revision, 2);
  EXPECT_EQ(after.reviewer, std::optional<std::string>("alice"));
  db.read([&](Connection& c) { EXPECT_EQ(get_image(c, img)->status, "captioned"); });
  CaptionEdit edit;
  edit.long_text = "two people ahead, one with a cane";
  db.write([&](Connection& c) { update_caption(c, cap.id, edit, "bob"); });
  auto revs = db.read([&](Connection& c) { return caption_revisions(c, cap.id); });
  ASSERT_EQ(revs.size(), 3u);
  EXPECT_EQ(revs[0].long_text, "two people ahead");
  EXPECT_EQ(revs[0].status, "pending");
  EXPECT_EQ(revs[2].editor, "bob");
  auto batch = db.read([](Connection& c) { return captioned_batch(c, 10); });
  ASSERT_EQ(batch.size(), 1u);
  EXPECT_EQ(batch[0].long_text, "two people ahead, one with a cane");
  CaptionEdit reject;
  reject.status = "rejected";
  db.write([&](Connection& c) { update_caption(c, cap.id, reject, "bob"); });
  db.read([&](Connection& c) { EXPECT_EQ(get_image(c, img)->status, "buffered"); });
  EXPECT_THROW(db.write([&](Connection& c) { insert_caption(c, 999, "x", "y", "operator:a", "accepted", "a"); }),
               StoreError);
}

TEST(Records, DeletingAnImageRemovesItsCaptionsAndBankRows) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Connection& c) {
    const auto img = insert_image(c, image('c')).first;
    const auto cap = insert_caption(c, img, "l", "s", "operator:a", "accepted", "a");
    BankEntry e;
    e.caption_id = cap.id;
    e.text = "l";
    e.embedding = {1, 0};
    append_bank_entry(c, "v0001", e);
    EXPECT_TRUE(delete_image(c, img));
  });
  db.read([](Connection& c) {
    EXPECT_TRUE(list_captions(c, {}, {}).empty());
    EXPECT_EQ(bank_size(c, "v0001"), 0);
  });
}

TEST(Records, ListsPageByCursor) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Connection& c) {
    for (char ch : std::string("defgh")) insert_image(c, image(ch));
  });
  auto p1 = db.read([](Connection& c) { return list_images(c, {}, {2, std::nullopt}); });
  ASSERT_EQ(p1.size(), 2u);
  auto p2 = db.read([&](Connection& c) { return list_images(c, {}, {2, p1.back().id}); });
  ASSERT_EQ(p2.size(), 2u);
  EXPECT_GT(p2[0].id, p1[1].id);
}

TEST(Records, JobsLeaseHeartbeatCancelAndRecovery) {
  TempDir dir;
  Database db(dir / "olivia.db");
  const auto id = db.write([](Connection& c) { return enqueue_job(c, "llu_update", {{"x", 1}}); });
  EXPECT_TRUE(db.read([](Connection& c) { return job_pending(c, "llu_update"); }));
  auto job = db.write([](Connection& c) { return claim_next_job(c, "w1", 100.0, 30.0); });
  ASSERT_TRUE(job);
  EXPECT_EQ(job->id, id);
  EXPECT_EQ(job->state, "running");
  EXPECT_EQ(job->attempts, 1);
  EXPECT_TRUE(db.write([&](Connection& c) { return heartbeat_job(c, id, "w1", 110.0, 30.0, 0.5, 3, 1.25); }));
  EXPECT_FALSE(db.write([&](Connection& c) { return heartbeat_job(c, id, "w2", 110.0, 30.0, 0.5, 3, 1.25); }));
  // A lease still valid is not recovered by another owner; an expired one is requeued.
  EXPECT_EQ(db.write([](Connection& c) { return recover_jobs(c, "w2", 120.0, 2, false); }), 0);
  EXPECT_EQ(db.write([](Connection& c) { return recover_jobs(c, "w2", 200.0, 2, false); }), 1);
  EXPECT_EQ(db.read([&](Connection& c) { return get_job(c, id)->state; }), "queued");
  // Second attempt expires too: failed, never left running.
  db.write([](Connection& c) { claim_next_job(c, "w1", 300.0, 30.0); });
  EXPECT_EQ(db.write([](Connection& c) { return recover_jobs(c, "w3", 0.0, 2, true); }), 1);
  auto failed = db.read([&](Connection& c) { return get_job(c, id); });
  EXPECT_EQ(failed->state, "failed");
  EXPECT_TRUE(failed->error.has_value());

  const auto q = db.write([](Connection& c) { return enqueue_job(c, "rebuild_bank", nlohmann::json::object()); });
  EXPECT_EQ(db.write([&](Connection& c) { return request_cancel(c, q); }), std::optional<std::string>("cancelled"));
  const auto r = db.write([](Connection& c) {
    auto id2 = enqueue_job(c, "rebuild_bank", nlohmann::json::object());
    claim_next_job(c, "w1", 0.0, 30.0);
    return id2;
  });
  EXPECT_EQ(db.write([&](Connection& c) { return request_cancel(c, r); }), std::optional<std::string>("running"));
  EXPECT_TRUE(db.read([&](Connection& c) { return cancel_requested(c, r); }));
  EXPECT_THROW(db.write([](Connection& c) { enqueue_job(c, "bogus", {}); }), StoreError);
}

TEST(Records, OneActiveModelAndNextVersionNames) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Connection& c) {
    EXPECT_EQ(next_model_version(c), "v0001");
    insert_model(c, {"v0001", "models/v0001", std::nullopt, {{"seed", 1}}, true, ""});
    insert_model(c, {"v0002", "models/v0002", std::string("v0001"), {}, false, ""});
    EXPECT_EQ(next_model_version(c), "v0003");
    EXPECT_THROW(insert_model(c, {"v0002", "x", std::nullopt, {}, false, ""}), StoreError);
  });
  EXPECT_EQ(db.read([](Connection& c) { return active_model(c)->version; }), "v0001");
  db.write([](Connection& c) { set_active_model(c, "v0002"); });
  auto all = db.read([](Connection& c) { return list_models(c); });
  ASSERT_EQ(all.size(), 2u);
  EXPECT_FALSE(all[0].active);
  EXPECT_TRUE(all[1].active);
  EXPECT_EQ(all[1].parent, std::optional<std::string>("v0001"));
  EXPECT_THROW(db.write([](Connection& c) { set_active_model(c, "v0009"); }), StoreError);
}

TEST(Records, BankRowsRoundTripPerVersion) {
  TempDir dir;
  Database db(dir / "olivia.db");
  std::vector<BankEntry> rows = {{0, std::nullopt, "seed one", {0.6f, 0.8f}}, {0, std::nullopt, "seed two", {1, 0}}};
  db.write([&](Connection& c) {
    replace_bank(c, "v0001", rows);
    replace_bank(c, "v0002", {rows[0]});
  });
  auto back = db.read([](Connection& c) { return load_bank(c, "v0001"); });
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].text, "seed one");
  EXPECT_EQ(back[0].embedding, (std::vector<float>{0.6f, 0.8f}));
  EXPECT_FALSE(back[0].caption_id);
  EXPECT_EQ(db.read([](Connection& c) { return bank_size(c, "v0002"); }), 1);
}

TEST(Records, BlobsAreWrittenOnceAndPathsAreValidated) {
  TempDir dir;
  BlobStore blobs(dir / "blobs");
  const auto s = sha('e');
  blobs.put(s, "hello");
  EXPECT_TRUE(blobs.exists(s));
  EXPECT_EQ(blobs.get(s), "hello");
  EXPECT_EQ(blobs.path_for(s), dir / "blobs" / "ee" / s);
  EXPECT_FALSE(std::filesystem::exists(blobs.path_for(s).string() + ".tmp"));
  EXPECT_THROW(blobs.path_for("../../etc/passwd"), StoreError);
  EXPECT_THROW(blobs.path_for(std::string(64, 'G')), StoreError);
  blobs.remove(s);
  EXPECT_THROW(blobs.get(s), StoreError);
}

TEST(Records, AuditEntriesAreAppendOnlyRows) {
  TempDir dir;
  Database db(dir / "olivia.db");
  db.write([](Connection& c) {
    audit(c, "alice", "caption.accept", "caption:1", {{"revision", 2}});
    audit(c, "bob", "model.activate", "model:v0002");
  });
  auto rows = db.read([](Connection& c) { return list_audit(c, {10, std::nullopt}); });
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].actor, "alice");
  EXPECT_EQ(rows[0].detail["revision"], 2);
  EXPECT_EQ(rows[1].action, "model.activate");
}

}  // namespace
}  // namespace olivia::store
