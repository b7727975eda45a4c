# The PyTorch parity test of the TPN forward (tests/model/parity/tpn_parity.py).
# Included at the end of tests/CMakeLists.txt.
add_executable(model_tpn_parity ${CMAKE_CURRENT_SOURCE_DIR}/model/parity/tpn_parity_main.cpp)
target_link_libraries(model_tpn_parity PRIVATE olivia_model)
olivia_target_defaults(model_tpn_parity)
if(NOT DEFINED OLIVIA_TORCH_PYTHON)
  set(OLIVIA_TORCH_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python interpreter with PyTorch for parity tests")
endif()
add_test(NAME model.tpn_parity
         COMMAND ${OLIVIA_TORCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/model/parity/tpn_parity.py
                 --helper $<TARGET_FILE:model_tpn_parity>)
set_tests_properties(model.tpn_parity PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
