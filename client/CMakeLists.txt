# olivia_client: the C++ client library; the `olivia` CLI (local tools and remote commands).
olivia_library(olivia_client)
target_link_libraries(olivia_client PUBLIC nlohmann_json::nlohmann_json olivia_version PRIVATE httplib::httplib)
# Only the header-only error base (olivia/model/error.hpp) is used: no link to olivia_model.
target_include_directories(olivia_client PUBLIC ${CMAKE_SOURCE_DIR}/model/include)

file(GLOB _cli_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(olivia ${_cli_srcs})
target_link_libraries(olivia PRIVATE olivia_client olivia_model olivia_sim)
olivia_target_defaults(olivia)
