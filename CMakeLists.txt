cmake_minimum_required(VERSION 3.25)
project(olivia_nav VERSION 0.6.0 LANGUAGES CXX C)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(OLIVIA_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(OLIVIA_BUILD_TESTS "Build the GoogleTest suite" ON)
option(OLIVIA_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(OLIVIA_NATIVE "Tune for the build machine (-march=native)" OFF)
option(OLIVIA_FUZZ "Build the libFuzzer harnesses of tests/fuzz (clang only; see scripts/fuzz)" OFF)
# The instruction set the binaries need (DECISIONS.md, "x86-64-v3"): AVX2 and FMA make
# Eigen's kernels 2-3x faster than the SSE2 baseline; empty builds for the baseline.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set(OLIVIA_ARCH "x86-64-v3" CACHE STRING "-march= for every target (empty: compiler default)")
else()
  set(OLIVIA_ARCH "" CACHE STRING "-march= for every target (empty: compiler default)")
endif()

# Applied to every translation unit alike: Eigen's alignment depends on the vector width,
# so objects built for different -march settings must never be linked together.
if(OLIVIA_NATIVE)
  add_compile_options(-march=native)
elseif(OLIVIA_ARCH)
  add_compile_options(-march=${OLIVIA_ARCH})
endif()

include(cmake/warnings.cmake)
include(cmake/version.cmake)

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
# Debian 12's cpp-httplib 0.11 ships a compiled library with a pkg-config file only.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPPHTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib>=0.11)
add_library(httplib::httplib ALIAS PkgConfig::CPPHTTPLIB)

if(OLIVIA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# libFuzzer builds (the `fuzz` preset): every library gets coverage instrumentation and
# ASan + UBSan; the harnesses in tests/fuzz add the fuzzer's main at link time.
if(OLIVIA_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "OLIVIA_FUZZ needs clang (libFuzzer); configure with the `fuzz` preset")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Where the committed default model lives; oliviad falls back to it.
set(OLIVIA_DEFAULT_MODEL_DIR "${CMAKE_SOURCE_DIR}/model/default" CACHE PATH "Default model version directory")

add_subdirectory(model)
add_subdirectory(store)
add_subdirectory(sim)
add_subdirectory(server)
add_subdirectory(client)

if(OLIVIA_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
if(OLIVIA_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(OLIVIA_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()
