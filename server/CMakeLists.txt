# olivia_server: config, handlers (plain structs in, structs out), the HTTP seam, jobs.
olivia_library(olivia_server)
target_link_libraries(olivia_server
  PUBLIC olivia_model olivia_store nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE httplib::httplib)
target_compile_definitions(olivia_server PRIVATE OLIVIA_DEFAULT_MODEL_DIR="${OLIVIA_DEFAULT_MODEL_DIR}"
                                                 OLIVIA_WEB_DIR="${CMAKE_SOURCE_DIR}/web")

add_executable(oliviad main/oliviad.cpp)
target_link_libraries(oliviad PRIVATE olivia_server)
olivia_target_defaults(oliviad)
