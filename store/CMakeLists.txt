# olivia_store: the SQLite store (WAL, migrations by user_version) and blob files.
olivia_library(olivia_store)
target_link_libraries(olivia_store PUBLIC olivia_base nlohmann_json::nlohmann_json PRIVATE SQLite::SQLite3 Threads::Threads)
