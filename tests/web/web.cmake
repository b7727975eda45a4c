# Browser tests of the operator console (web/): playwright-core driving Debian's
# Chromium against a real oliviad started by the test. run.sh skips (77) only when
# node or chromium is missing, and runs `npm ci` when tests/web/node_modules is not there.
# Screenshots and daemon logs go to <build>/web-artifacts.
#   web.console: the shell, every view, the static routes (needs only the service routes).
#   web.flows:   caption, import/export, an update job, activation, planning (the API routes).
foreach(_suite console flows)
  add_test(NAME web.${_suite}
           COMMAND ${CMAKE_COMMAND} -E env
                   "OLIVIA_OLIVIAD=$<TARGET_FILE:oliviad>"
                   "OLIVIA_WEB_ARTIFACTS=${CMAKE_BINARY_DIR}/web-artifacts"
                   ${CMAKE_CURRENT_LIST_DIR}/run.sh ${_suite}.test.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_LIST_DIR})
  set_tests_properties(web.${_suite} PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS web RESOURCE_LOCK olivia_web_browser)
endforeach()
# web.screenshots: `scripts/screenshots --check`: the README's console pictures made from a
# real daemon (simulated frames with their captions, a 4-step llu_update followed live, a
# plan of a frame with its LiDAR and goal), each checked: 1280x800, not near-uniform, the
# camera frame, thumbnails and loss chart drawn. Pictures in <build>/web-artifacts/screenshots.
add_test(NAME web.screenshots
         COMMAND ${CMAKE_COMMAND} -E env
                 "OLIVIA_OLIVIAD=$<TARGET_FILE:oliviad>"
                 "OLIVIA_CLI=$<TARGET_FILE:olivia>"
                 "OLIVIA_WEB_ARTIFACTS=${CMAKE_BINARY_DIR}/web-artifacts"
                 ${CMAKE_SOURCE_DIR}/scripts/screenshots --check --out ${CMAKE_BINARY_DIR}/web-artifacts/screenshots
         WORKING_DIRECTORY ${CMAKE_CURRENT_LIST_DIR})
set_tests_properties(web.screenshots PROPERTIES
  SKIP_RETURN_CODE 77 TIMEOUT 180 LABELS web RESOURCE_LOCK olivia_web_browser)
