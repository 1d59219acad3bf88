#!/usr/bin/env bash
# Time-boxed cargo-fuzz run of the fuzz/ targets (libFuzzer; the stable toolchain with RUSTC_BOOTSTRAP=1):
#   request  raw request bodies -> parse_request -> mesh (seeds: tests/data/shapes, dictionary fuzz/request.dict)
#   polygon  structured polygons (outer, holes, features, scale 1e-300..1e300, size, algorithm) -> mesh
#   dxf      raw DXF text -> input::dxf::section (seeds: tests/data/dxf)
#   scripts/fuzz.sh [SECONDS_PER_TARGET]   (default 60 per target)
# FUZZ_TARGETS chooses the targets (default "request polygon", what CI runs). The dxf target fuzzes the third-party
# dxf crate, which panics on some inputs (one found and worked around: input::dxf::without_header_dates); the
# service catches such a panic and answers 422, but under libFuzzer every panic aborts, so CI does not gate on it:
#   FUZZ_TARGETS=dxf scripts/fuzz.sh 60
# Built without cfg(fuzzing) (--no-cfg-fuzzing): spade checks its whole hull after every bulk insertion when built
# for fuzzing, which is spade's own self-test and quadratic in the hull: a mutated u_channel at h = 0.97 took 22 s
# there (0.18 s in a release build), past libFuzzer's time-out, inside spade where no deadline reaches. The
# pipeline's own checks do not depend on cfg(fuzzing).
# Installs cargo-fuzz when missing. A crash or a time-out (an input slower than 10 s) fails the run and prints
# the input in base64: add it to fuzz/regressions/ (replayed by tests/fuzz_regressions.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
export RUSTC_BOOTSTRAP=1
# the instrumented build of every dependency takes minutes: keep it outside the work tree, like cargo's registry
export CARGO_TARGET_DIR=${QUADMESH_FUZZ_TARGET_DIR:-$HOME/.cache/quadmesh/fuzz-target}
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "installing cargo-fuzz"
  cargo install cargo-fuzz --locked --quiet
fi
mkdir -p fuzz/corpus/request fuzz/corpus/polygon fuzz/corpus/dxf
cp tests/data/dxf/*.dxf fuzz/corpus/dxf/
cp tests/data/shapes/*.json fuzz/corpus/request/
cp fuzz/regressions/*.json fuzz/corpus/request/ 2>/dev/null || true
t0=$(date +%s)
cargo fuzz build --release --no-cfg-fuzzing
echo "fuzz build: $(( $(date +%s) - t0 )) s"
rc=0
for target in ${FUZZ_TARGETS:-request polygon}; do
  args=(-max_total_time="$secs" -timeout=10 -rss_limit_mb=4096 -print_final_stats=1)
  [ "$target" = request ] && args+=(-dict=fuzz/request.dict)
  echo "== fuzz $target for $secs s"
  if ! cargo fuzz run --release --no-cfg-fuzzing "$target" "fuzz/corpus/$target" -- "${args[@]}" 2>"fuzz/$target.log"; then
    rc=1
    tail -40 "fuzz/$target.log"
    for a in fuzz/artifacts/"$target"/*; do
      [ -f "$a" ] || continue
      echo "artifact $a (base64):"
      base64 -w0 "$a"; echo
    done
  else
    grep -E "^stat::|Done [0-9]+ runs" "fuzz/$target.log" | head -8
  fi
done
exit "$rc"
