# Tests mirror sources: tests/<folder>/<name>_test.cpp becomes the executable
# <folder>_<name>_test, discovered by ctest as "<folder>.<name>.<Suite>.<Test>".
# A folder may add its own targets (Python parity scripts, fuzz smoke runs) in
# tests/<folder>/extra.cmake.
add_library(olivia_test_support STATIC support/test_support.cpp support/process.cpp)
# store/src: tests may read a database file with raw SQL (store/src/sql.hpp), as an
# outside observer would; the server and the client may not (SQL is private to store/).
target_include_directories(olivia_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support ${CMAKE_SOURCE_DIR}/store/src)
target_link_libraries(olivia_test_support PUBLIC GTest::gtest Threads::Threads)
target_compile_definitions(olivia_test_support PUBLIC OLIVIA_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                                      OLIVIA_BINARY_DIR="${CMAKE_BINARY_DIR}")
olivia_target_defaults(olivia_test_support)

function(olivia_test_suite folder)
  file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cpp)
  foreach(_src ${_srcs})
    get_filename_component(_name ${_src} NAME_WE)
    string(REGEX REPLACE "_test$" "" _short ${_name})
    set(_exe ${folder}_${_name})
    add_executable(${_exe} ${_src})
    target_link_libraries(${_exe} PRIVATE olivia_test_support GTest::gtest_main ${ARGN})
    olivia_target_defaults(${_exe})
    gtest_discover_tests(${_exe} TEST_PREFIX "${folder}.${_short}." DISCOVERY_TIMEOUT 60
                         PROPERTIES TIMEOUT 900)
  endforeach()
  include(${CMAKE_CURRENT_SOURCE_DIR}/${folder}/extra.cmake OPTIONAL)
endfunction()

olivia_test_suite(model olivia_model)
olivia_test_suite(store olivia_store)
olivia_test_suite(sim olivia_sim)
olivia_test_suite(server olivia_server httplib::httplib)
olivia_test_suite(client olivia_client olivia_server httplib::httplib)
include(${CMAKE_CURRENT_SOURCE_DIR}/model/tokenizer.cmake OPTIONAL)
include(${CMAKE_CURRENT_SOURCE_DIR}/docker.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/web/web.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/model/tpn.cmake OPTIONAL)
# libFuzzer harnesses (tests/fuzz): scripts/fuzz builds the `fuzz` preset (clang,
# build/fuzz; the first run compiles every library it links, hence the long timeout),
# replays each harness's committed corpus, then runs a fixed number of executions from
# a fixed seed (timed exploration is `scripts/fuzz --seconds N`, by hand). Skipped (77)
# only when clang++ or libFuzzer is missing.
add_test(NAME fuzz.short COMMAND ${CMAKE_SOURCE_DIR}/scripts/fuzz --runs 40000 --seed 1 request=4000
         json lidar image safetensors tokenizer WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(fuzz.short PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 1500 LABELS fuzz RESOURCE_LOCK olivia_fuzz_build)
