# Extra server tests. Included by tests/CMakeLists.txt inside olivia_test_suite(server ...).
# server.contract: server/api/openapi.json checked as a document, then the real oliviad
# with the committed model, every operation called and every answer validated against
# the spec (tests/server/contract_test.py). Debian's python3-jsonschema lives in
# /usr/bin/python3 (scripts/bootstrap); 77 (skipped) only when it is not importable.
add_test(NAME server.contract
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/contract_test.py
                 --oliviad $<TARGET_FILE:oliviad> --model ${OLIVIA_DEFAULT_MODEL_DIR}
                 --spec ${CMAKE_SOURCE_DIR}/server/api/openapi.json)
set_tests_properties(server.contract PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120 LABELS contract)
