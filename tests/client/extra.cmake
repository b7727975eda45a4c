# Extra client tests. Included by tests/CMakeLists.txt inside olivia_test_suite(client ...).
# (The SHA-256 that `olivia train` writes into a model card is olivia_base's, tested in
# tests/model/base_test.cpp.)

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
