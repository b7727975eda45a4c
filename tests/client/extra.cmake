# Extra client tests. Included by tests/CMakeLists.txt inside olivia_test_suite(client ...).
# client.cli checks the CLI's SHA-256 (client/cli/sha256.cpp: the data set hashes that
# `olivia train` writes into a model card) directly: the file is compiled in, with the
# libcrypto it uses.
find_package(OpenSSL REQUIRED)
target_sources(client_cli_test PRIVATE ${CMAKE_SOURCE_DIR}/client/cli/sha256.cpp)
target_include_directories(client_cli_test PRIVATE ${CMAKE_SOURCE_DIR}/client/cli)
target_link_libraries(client_cli_test PRIVATE OpenSSL::Crypto)

# client.python: the Python client (client/python) installed with pip into a temp
# directory, then run against the real oliviad with the committed model, and its retry
# rules against a scripted local HTTP server (tests/client/python_client_test.py).
# Debian's pip and setuptools live in /usr/bin/python3 (scripts/bootstrap); 77 (skipped)
# only when they are not importable.
add_test(NAME client.python
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/client/python_client_test.py
                 --oliviad $<TARGET_FILE:oliviad> --model ${OLIVIA_DEFAULT_MODEL_DIR}
                 --package ${CMAKE_SOURCE_DIR}/client/python)
set_tests_properties(client.python PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120 LABELS python)
