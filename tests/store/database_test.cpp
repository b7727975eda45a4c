#include "olivia/store/database.hpp"

#include "sql.hpp"

#include <gtest/gtest.h>

#include <thread>

#include "test_support.hpp"

namespace olivia::store {
namespace {

using olivia::test::TempDir;

TEST(Database, FreshFileIsMigratedToLatestInWalWithForeignKeys) {
  TempDir dir;
  Database db(dir / "olivia.db");
  EXPECT_EQ(db.schema_version(), latest_schema_version());
  db.read([](Reader& tx) {
    Connection& c = sql(tx);
    auto mode = c.prepare("PRAGMA journal_mode");
    ASSERT_TRUE(mode.step());
    EXPECT_EQ(mode.col_text(0), "wal");
    auto fk = c.prepare("PRAGMA foreign_keys");
    ASSERT_TRUE(fk.step());
    EXPECT_EQ(fk.col_int(0), 1);
    EXPECT_EQ(c.user_version(), latest_schema_version());
  });
  EXPECT_EQ(db.integrity_check(), "ok");
}

TEST(Database, MigrationsAreNumberedWithoutGaps) {
  int expected = 1;
  for (const auto& m : migrations()) EXPECT_EQ(m.version, expected++);
}

TEST(Database, UpgradeFromAnOlderSchemaKeepsRows) {
  TempDir dir;
  const auto file = dir / "olivia.db";
  {
    DatabaseOptions old;
    old.target_version = 1;
    Database db(file, old);
    ASSERT_EQ(db.schema_version(), 1);
    db.write([](Writer& tx) {
      Connection& c = sql(tx);
      c.prepare("INSERT INTO audit_log(actor, action, subject) VALUES ('t', 'test.upgrade', 'x')")
          .run();
    });
    // Version 2's tables do not exist yet.
    EXPECT_THROW(db.read([](Reader& tx) {
      Connection& c = sql(tx);
      return c.prepare("SELECT 1 FROM images");
    }),
                 StoreError);
  }
  Database db(file);
  EXPECT_EQ(db.schema_version(), latest_schema_version());
  auto n = db.read([](Reader& tx) {
    Connection& c = sql(tx);
    auto st = c.prepare("SELECT count(*) FROM audit_log WHERE action = 'test.upgrade'");
    st.step();
    return st.col_int(0);
  });
  EXPECT_EQ(n, 1);
  db.read([](Reader& tx) {
    Connection& c = sql(tx);
    return c.prepare("SELECT count(*) FROM images").step();
  });
}

TEST(Database, RefusesADatabaseNewerThanTheBinary) {
  TempDir dir;
  const auto file = dir / "olivia.db";
  {
    Database db(file);
    db.write([](Writer& tx) {
      Connection& c = sql(tx);
      c.exec("PRAGMA user_version = " + std::to_string(latest_schema_version() + 5));
    });
  }
  try {
    Database db(file);
    FAIL() << "a newer database was opened";
  } catch (const StoreError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kConflict);
    EXPECT_NE(std::string(e.what()).find("newer than this binary"), std::string::npos) << e.what();
  }
}

TEST(Database, RefusesAFileThatIsNotADatabase) {
  TempDir dir;
  const auto file = dir / "olivia.db";
  olivia::test::write_file(file, std::string(4096, 'x'));
  try {
    Database db(file);
    FAIL() << "garbage opened as a database";
  } catch (const StoreError& e) {
    EXPECT_TRUE(e.kind() == ErrorKind::kCorrupt || e.kind() == ErrorKind::kIo) << e.what();
  }
}

TEST(Database, WriteRollsBackWhenTheCallbackThrows) {
  TempDir dir;
  Database db(dir / "olivia.db");
  EXPECT_THROW(db.write([](Writer& tx) {
    Connection& c = sql(tx);
    c.prepare("INSERT INTO settings(key, value) VALUES ('a', '1')").run();
    throw std::runtime_error("boom");
  }),
               std::runtime_error);
  auto n = db.read([](Reader& tx) {
    Connection& c = sql(tx);
    auto st = c.prepare("SELECT count(*) FROM settings");
    st.step();
    return st.col_int(0);
  });
  EXPECT_EQ(n, 0);
}

TEST(Database, ForeignKeysAreEnforcedOnWrites) {
  TempDir dir;
  Database db(dir / "olivia.db");
  EXPECT_THROW(db.write([](Writer& tx) {
    Connection& c = sql(tx);
    c.prepare(
         "INSERT INTO captions(image_id, long_text, short_text, source, status) "
         "VALUES (999, 'l', 's', 'operator:a', 'accepted')")
        .run();
  }),
               StoreError);
}

TEST(Database, ConcurrentWritersAllCommit) {
  TempDir dir;
  Database db(dir / "olivia.db");
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&db, t] {
      for (int i = 0; i < 25; ++i) {
        db.write([&](Writer& tx) {
          Connection& c = sql(tx);
          c.prepare("INSERT INTO settings(key, value) VALUES (?1, 'v')")
              .bind(1, std::to_string(t) + "-" + std::to_string(i))
              .run();
        });
      }
    });
  }
  for (auto& th : threads) th.join();
  auto n = db.read([](Reader& tx) {
    Connection& c = sql(tx);
    auto st = c.prepare("SELECT count(*) FROM settings");
    st.step();
    return st.col_int(0);
  });
  EXPECT_EQ(n, 100);
}

}  // namespace
}  // namespace olivia::store
