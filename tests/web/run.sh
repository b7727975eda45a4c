#!/usr/bin/env bash
# Runs one browser-test file of the web console (console.test.mjs, flows.test.mjs)
# with node's test runner. Exit 77 (ctest SKIP_RETURN_CODE) only when node or
# Chromium is missing; installs playwright-core with `npm ci` when node_modules is not there.
#   tests/web/run.sh console.test.mjs        OLIVIA_OLIVIAD=path/to/oliviad (default build/release)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
file="${1:?usage: run.sh FILE.test.mjs}"
chromium="${OLIVIA_CHROMIUM:-/usr/bin/chromium}"

if ! command -v node >/dev/null 2>&1; then
  echo "web tests: node is not installed (scripts/bootstrap installs nodejs); skipped" >&2
  exit 77
fi
if [[ ! -x "$chromium" ]]; then
  echo "web tests: no Chromium at $chromium (scripts/bootstrap installs chromium); skipped" >&2
  exit 77
fi
if [[ ! -f "$here/node_modules/playwright-core/package.json" ]]; then
  if ! command -v npm >/dev/null 2>&1; then
    echo "web tests: npm is missing, cannot install playwright-core (scripts/bootstrap installs npm)" >&2
    exit 1
  fi
  # One installer at a time when ctest runs both files in parallel.
  exec 9>"${TMPDIR:-/tmp}/olivia-web-npm-ci.lock"
  flock 9
  if [[ ! -f "$here/node_modules/playwright-core/package.json" ]]; then
    echo "web tests: npm ci in $here" >&2
    npm ci --prefix "$here" --no-audit --no-fund --loglevel=error >&2
  fi
  flock -u 9
fi
cd "$here"
exec node --test --test-reporter=spec --test-concurrency=1 "$here/$file"
