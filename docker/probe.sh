#!/bin/bash
# Tiny HTTP probe for HEALTHCHECK: exits 0 when GET PATH on the local daemon answers 200.
# Uses bash's /dev/tcp so the image needs no curl.   olivia-probe /readyz [PORT]
path=${1:-/readyz}
port=${2:-${OLIVIA_LISTEN##*:}}
port=${port:-8080}
exec 3<>"/dev/tcp/127.0.0.1/$port" || exit 1
printf 'GET %s HTTP/1.0\r\nHost: localhost\r\n\r\n' "$path" >&3
IFS= read -r -t 3 status <&3 || exit 1
[[ "$status" == HTTP/1.?" 200"* ]]
