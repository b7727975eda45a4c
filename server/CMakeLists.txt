# olivia_server: config, handlers (plain structs in, structs out), the HTTP seam, jobs.
find_package(OpenSSL REQUIRED)
olivia_library(olivia_server)
target_link_libraries(olivia_server
  PUBLIC olivia_model olivia_store olivia_version nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE httplib::httplib OpenSSL::Crypto)
target_compile_definitions(olivia_server PRIVATE OLIVIA_DEFAULT_MODEL_DIR="${OLIVIA_DEFAULT_MODEL_DIR}"
                                                 OLIVIA_WEB_DIR="${CMAKE_SOURCE_DIR}/web")

add_executable(oliviad main/oliviad.cpp)
target_link_libraries(oliviad PRIVATE olivia_server)
olivia_target_defaults(oliviad)

# The OpenAPI document is compiled in, so a container needs no extra files; editing it
# re-runs CMake (file(READ) alone would leave the old copy compiled in).
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/api/openapi.json OLIVIA_OPENAPI_JSON)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/api/openapi.json)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/api/openapi_spec.cpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/openapi_spec.cpp @ONLY)
target_sources(olivia_server PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/openapi_spec.cpp)
target_compile_definitions(olivia_server PRIVATE OLIVIA_OPENAPI_FILE="${CMAKE_CURRENT_SOURCE_DIR}/api/openapi.json")

