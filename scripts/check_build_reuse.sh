#!/usr/bin/env bash
# Fails when the test-only dependencies change the features of a dependency the service itself builds: then
# `cargo test` after `cargo run` (the README's two commands) would rebuild those crates instead of reusing them.
set -euo pipefail
cd "$(dirname "$0")/.."
tree() { cargo tree --locked --prefix none -f '{p}|{f}' -e "$1" | sed 's/ (\*)$//' | sort -u; }
normal=$(tree normal,build)
with_dev=$(tree normal,build,dev)
# a package of the normal build whose feature set differs once dev-dependencies are added
changed=$(comm -13 <(echo "$normal") <(echo "$with_dev") | cut -d'|' -f1 | sort -u |
  comm -12 - <(echo "$normal" | cut -d'|' -f1 | sort -u) || true)
if [ -n "$changed" ]; then
  echo "test-only dependencies change the features of: $changed" >&2
  exit 1
fi
echo "build reuse: the test build keeps every feature of the normal build"
