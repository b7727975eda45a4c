# The tokenizer's parity check against the independent Python reference
# (tests/model/parity/clip_tokenizer_ref.py, Debian's /usr/bin/python3 + python3-regex).
# gtest_discover_tests already lists model.tokenizer.PythonParity.*, which skips when the
# Python side is missing; this entry makes a missing reference a failure instead.
if(TARGET model_tokenizer_test)
  add_test(NAME model.tokenizer.python_parity
           COMMAND model_tokenizer_test --gtest_filter=PythonParity.*)
  set_tests_properties(model.tokenizer.python_parity PROPERTIES
                       ENVIRONMENT "OLIVIA_REQUIRE_PYTHON_PARITY=1" TIMEOUT 600
                       LABELS "parity")
endif()

# The preprocessing test builds its PNG/JPEG fixtures with OpenCV's encoders.
if(TARGET model_preprocess_test)
  target_include_directories(model_preprocess_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(model_preprocess_test PRIVATE ${OpenCV_LIBS})
endif()
