# libFuzzer harnesses (OLIVIA_FUZZ=ON, clang; the `fuzz` preset). One executable per
# tests/fuzz/<name>_fuzz.cpp, seeds in tests/fuzz/corpus/<name>/. scripts/fuzz builds
# and runs them; the libraries of this build carry -fsanitize=fuzzer-no-link (top-level
# CMakeLists.txt), the harnesses link libFuzzer's main.
function(olivia_fuzz_target name)
  add_executable(${name}_fuzz ${CMAKE_CURRENT_SOURCE_DIR}/${name}_fuzz.cpp)
  target_link_libraries(${name}_fuzz PRIVATE ${ARGN})
  target_compile_options(${name}_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
  olivia_target_defaults(${name}_fuzz)
endfunction()

olivia_fuzz_target(request olivia_server)
olivia_fuzz_target(json olivia_server)
olivia_fuzz_target(lidar olivia_model)
olivia_fuzz_target(image olivia_model)
olivia_fuzz_target(safetensors olivia_model)
olivia_fuzz_target(tokenizer olivia_model)
target_compile_definitions(tokenizer_fuzz PRIVATE OLIVIA_DEFAULT_MODEL_DIR="${OLIVIA_DEFAULT_MODEL_DIR}")

# The seed writer (by hand; see make_corpus.cpp). Not a fuzzer: linked without libFuzzer.
add_executable(fuzz_make_corpus ${CMAKE_CURRENT_SOURCE_DIR}/make_corpus.cpp)
target_link_libraries(fuzz_make_corpus PRIVATE olivia_model ${OpenCV_LIBS})
target_include_directories(fuzz_make_corpus SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
olivia_target_defaults(fuzz_make_corpus)
