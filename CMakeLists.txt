cmake_minimum_required(VERSION 3.25)
project(olivia_nav VERSION 0.1.0 LANGUAGES CXX C)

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

include(cmake/warnings.cmake)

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
if(OLIVIA_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()
