# Extra model tests: the PyTorch parity test of the SC-CLIP encoders and losses.
# Included by tests/CMakeLists.txt inside olivia_test_suite(model ...).
add_executable(model_clip_parity ${CMAKE_CURRENT_SOURCE_DIR}/model/parity/clip_parity_main.cpp)
target_link_libraries(model_clip_parity PRIVATE olivia_model)
olivia_target_defaults(model_clip_parity)

# Debian's python3-torch lives in /usr/bin/python3 (not a pyenv python on PATH).
set(OLIVIA_TORCH_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python interpreter with PyTorch for parity tests")
add_test(NAME model.clip_parity
         COMMAND ${OLIVIA_TORCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/model/parity/clip_parity.py
                 --helper $<TARGET_FILE:model_clip_parity>)
# 77: torch is not installed (the script checks and exits with it).
set_tests_properties(model.clip_parity PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
# A plain 77-position CLIP checkpoint runs as CLIP (no Long-CLIP stretch unless asked),
# captions longer than the 20 positions Long-CLIP keeps.
add_test(NAME model.clip_parity_plain77
         COMMAND ${OLIVIA_TORCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/model/parity/clip_parity.py
                 --helper $<TARGET_FILE:model_clip_parity> --plain-clip77)
set_tests_properties(model.clip_parity_plain77 PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
