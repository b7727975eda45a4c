# olivia_client: the C++ client library; the `olivia` CLI (local tools and remote commands).
olivia_library(olivia_client)
# olivia_base (model/base: the error base, base64) and nothing of olivia_model, so the
# library pulls in no PCL, OpenCV or Eigen.
target_link_libraries(olivia_client PUBLIC olivia_base nlohmann_json::nlohmann_json olivia_version
                                    PRIVATE httplib::httplib)

# The CLI parses its command line with CLI11 (Debian 12: libcli11-dev 2.1, header-only)
# and hashes data sets with olivia_base's SHA-256 (libcrypto).
find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp)
if(NOT CLI11_INCLUDE_DIR)
  message(FATAL_ERROR "CLI11 not found (CLI/CLI.hpp): install libcli11-dev (scripts/bootstrap)")
endif()
file(GLOB _cli_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(olivia ${_cli_srcs})
target_include_directories(olivia PRIVATE ${CLI11_INCLUDE_DIR})
target_link_libraries(olivia PRIVATE olivia_client olivia_model olivia_sim)
# Every command file includes CLI/CLI.hpp: compile it once.
target_precompile_headers(olivia PRIVATE <CLI/CLI.hpp>)
olivia_target_defaults(olivia)

# The man page, olivia.1, from `olivia --help-all` and `olivia --version` (help2man),
# and the bash completion script from `olivia completion bash`; both beside the binary.
# Not in sanitizer or fuzzing builds (they would run the instrumented binary at build time).
if(NOT OLIVIA_SANITIZE AND NOT OLIVIA_FUZZ AND NOT CMAKE_CROSSCOMPILING)
  find_program(HELP2MAN_EXECUTABLE help2man)
  set(_olivia_docs ${CMAKE_CURRENT_BINARY_DIR}/olivia.bash-completion)
  add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/olivia.bash-completion
                     COMMAND $<TARGET_FILE:olivia> completion bash > ${CMAKE_CURRENT_BINARY_DIR}/olivia.bash-completion
                     DEPENDS olivia
                     COMMENT "bash completion for olivia")
  if(HELP2MAN_EXECUTABLE)
    add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/olivia.1
                       COMMAND ${HELP2MAN_EXECUTABLE} --no-info --section 1
                               --help-option=--help-all --version-option=--version
                               --name "OLiVia-Nav tools: data sets, training, evaluation and a client of oliviad"
                               --output ${CMAKE_CURRENT_BINARY_DIR}/olivia.1 $<TARGET_FILE:olivia>
                       DEPENDS olivia VERBATIM
                       COMMENT "olivia.1 (help2man)")
    list(APPEND _olivia_docs ${CMAKE_CURRENT_BINARY_DIR}/olivia.1)
  else()
    message(STATUS "help2man not found: the olivia(1) man page is not built (apt-get install help2man)")
  endif()
  add_custom_target(olivia_docs ALL DEPENDS ${_olivia_docs})
endif()
