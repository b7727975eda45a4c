# olivia_target_defaults(<target>): the project's warning and optimisation flags.
function(olivia_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-missing-field-initializers)
endfunction()

# olivia_library(<name> <folder-dir>): one library per top-level folder, public
# headers in <folder>/include/olivia/<folder>/, sources in <folder>/src/. Static
# unless BUILD_SHARED_LIBS is on (the asan preset: 47 executables each linking
# every library statically with debug info made a 7 GB tree and a long link).
function(olivia_library name)
  file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
  add_library(${name} ${_srcs})
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                     PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  olivia_target_defaults(${name})
endfunction()
