# One project version (project(... VERSION) in the top CMakeLists.txt) and the git
# commit the tree was configured from, as the generated header olivia/version.hpp
# (target olivia_version): `oliviad --version`, `olivia --version`, /healthz,
# olivia_build_info on /metrics and the client's User-Agent all read it.
#
# The commit is taken at configure time (`git rev-parse --short HEAD`): a build after a
# new commit without re-running cmake reports the older one. "unknown" outside a git
# checkout (a source archive, the container build: .dockerignore drops .git); set
# -DOLIVIA_GIT_COMMIT=... to name it there.
set(OLIVIA_GIT_COMMIT "" CACHE STRING "commit to report (empty: git rev-parse --short HEAD at configure time)")
set(_olivia_commit "${OLIVIA_GIT_COMMIT}")
if(NOT _olivia_commit)
  set(_olivia_commit "unknown")
  find_package(Git QUIET)
  if(GIT_FOUND)
    execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short HEAD
                    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}
                    RESULT_VARIABLE _git_rc OUTPUT_VARIABLE _git_out ERROR_QUIET
                    OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(_git_rc EQUAL 0 AND _git_out MATCHES "^[0-9a-f]+$")
      set(_olivia_commit "${_git_out}")
    endif()
  endif()
endif()
set(OLIVIA_VERSION "${PROJECT_VERSION}")
set(OLIVIA_COMMIT "${_olivia_commit}")
message(STATUS "OLiVia-Nav ${OLIVIA_VERSION} (commit ${OLIVIA_COMMIT})")
# configure_file rewrites the header only when its text changes: the few files that
# include it rebuild when the version or the commit does, nothing else.
configure_file(${CMAKE_CURRENT_LIST_DIR}/version.hpp.in ${CMAKE_BINARY_DIR}/generated/olivia/version.hpp @ONLY)
add_library(olivia_version INTERFACE)
target_include_directories(olivia_version INTERFACE ${CMAKE_BINARY_DIR}/generated)
