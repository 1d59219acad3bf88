#!/usr/bin/env bash
# Schemathesis against the running service's /openapi.json on 127.0.0.1: no 5xx, every answer conforms to the
# spec (status codes, content types, headers, bodies), schema-invalid requests are refused.
#   scripts/schemathesis.sh [--bin PATH] [--max-time SECONDS]   (default: target/debug/quadmesh, 120 s)
# Installs schemathesis from PyPI when missing. The run is bounded by --max-time and stops by itself.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/debug/quadmesh
max_time=120
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) bin=$2; shift ;;
    --max-time) max_time=$2; shift ;;
    *) echo "schemathesis.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
version=4.32.5
if ! schemathesis --version 2>/dev/null | grep -q "$version"; then
  python3 -m pip install --quiet --disable-pip-version-check "schemathesis==$version"
fi
[ -x "$bin" ] || cargo build --locked --bin quadmesh
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
addr=127.0.0.1:$port
work=$(mktemp -d)
log=$work/server.log
# short deadlines: a generated request can ask for a large mesh; it gets its answer (200 or 503) quickly
RUST_LOG=warn "$bin" serve --listen "$addr" --deadline-ms 3000 --max-deadline-ms 5000 >"$log" 2>&1 &
pid=$!
trap 'kill "$pid" 2>/dev/null || true; rm -rf "$work"' EXIT
for _ in $(seq 1 100); do
  "$bin" health --listen "$addr" 2>/dev/null && break
  sleep 0.1
done
"$bin" health --listen "$addr"
# positive_data_acceptance is left out: a request can match the schema and still be an invalid polygon (422)
rc=0
# run from a scratch folder: schemathesis keeps its cache (.schemathesis/) in the working directory
(cd "$work" && NO_COLOR=1 schemathesis run "http://$addr/openapi.json" \
  --checks all --exclude-checks positive_data_acceptance \
  --max-time "$max_time" --workers 2 --max-response-time 30 \
  --suppress-health-check too_slow,filter_too_much,data_too_large) || rc=$?
if grep -q "panicked" "$log"; then
  echo "the service log has a panic:"; grep -A3 "panicked" "$log" | head -20; rc=1
fi
kill -TERM "$pid"; wait "$pid" || true
exit "$rc"
