#!/usr/bin/env bash
# The default test suite while two CPU-bound processes keep both cores busy (`make test-loaded`).
# Timing-sensitive tests fail here first; the README says how the suite is checked this way.
# RUNS (default 1) repeats the suite; every run must pass.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${RUNS:-1}
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT INT TERM
for _ in 1 2; do
  .venv/bin/python -c 'while True: pass' &
  pids+=($!)
done
echo "test-loaded: load processes ${pids[*]}; $runs run(s)"
for i in $(seq 1 "$runs"); do
  echo "test-loaded: run $i of $runs"
  .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
done
