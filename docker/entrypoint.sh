#!/bin/bash
# Container entry point.
#   serve [oliviad flags]       start the daemon (the default)
#   token create|list|revoke    manage API tokens in the /data store
#   olivia ARGS                 the CLI, against this container's daemon by default
#   anything else               run as given
set -euo pipefail
if [[ -z "${OLIVIA_TOKENS:-}" && -r /run/secrets/olivia_tokens ]]; then
  export OLIVIA_TOKENS=/run/secrets/olivia_tokens
fi
cmd=${1:-serve}
[[ $# -gt 0 ]] && shift
case "$cmd" in
  serve) exec oliviad "$@" ;;
  -*)    exec oliviad "$cmd" "$@" ;;
  token)
    if [[ " $* " != *" --data "* ]]; then set -- "$@" --data "${OLIVIA_DATA:-/data}"; fi
    exec oliviad token "$@" ;;
  *)     exec "$cmd" "$@" ;;
esac
