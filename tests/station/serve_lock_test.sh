#!/usr/bin/env bash
# One `handstation serve` per data folder, with the real processes: serve_lock_test.sh <handstation> <work folder>
#  1. a second serve on the folder exits non-zero naming the first one's pid, and the first serves on;
#  2. a restart with --wait-for-lock starts once the first has stopped (SIGTERM).
# Every wait is on a condition (a line in a log, a process gone), bounded at 60 s.
set -euo pipefail
exe="$1"
work="$2/serve_lock"
rm -rf "$work"
mkdir -p "$work"
data="$work/data"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT
fail() { echo "FAILED: $*"; for f in "$work"/*.log; do echo "--- $f"; cat "$f"; done; exit 1; }
wait_for_line() {  # <log> <regex>
  for _ in $(seq 6000); do grep -qE "$2" "$1" 2>/dev/null && return 0; sleep 0.01; done
  fail "no '$2' in $1 within 60 s"
}

"$exe" serve --data "$data" --test-stages --port 0 > "$work/first.log" 2>&1 &
first=$!
pids+=("$first")
wait_for_line "$work/first.log" 'http://127\.0\.0\.1:[0-9]+/'
url=$(grep -oE 'http://127\.0\.0\.1:[0-9]+' "$work/first.log")

set +e
"$exe" serve --data "$data" --test-stages --port 0 > "$work/second.log" 2>&1
rc=$?
set -e
[ "$rc" -ne 0 ] || fail "a second serve on $data started (exit 0)"
grep -q "data folder $data is in use by process $first (lock file $data/serve.lock" "$work/second.log" ||
  fail "the second serve's error does not name the first one's pid $first"
grep -q "handstation serve: http" "$work/second.log" && fail "the second serve listened"
curl -fsS "$url/api/health" > /dev/null || fail "the first serve stopped answering"
echo "ok - a second serve is refused: $(tail -n 1 "$work/second.log")"

"$exe" serve --data "$data" --test-stages --port 0 --wait-for-lock 60 > "$work/restart.log" 2>&1 &
restart=$!
pids+=("$restart")
wait_for_line "$work/restart.log" 'taking the lock'
kill -TERM "$first"
wait "$first" || true
wait_for_line "$work/restart.log" 'http://127\.0\.0\.1:[0-9]+/'
echo "ok - a restart waits for the old serve and then starts"
kill -TERM "$restart"
wait "$restart" || true
