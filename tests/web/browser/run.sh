#!/usr/bin/env bash
# CTest entry of the browser tests: run.sh <test script> <handstation executable> <work folder> [args...]
# Exits 77 (CTest skip) when node, npm or Chromium is missing; installs
# playwright-core from npm (pinned by package-lock.json) into the work folder.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
script="$1"
exe="$2"
work="$3"
shift 3
chromium="${CHROMIUM:-/usr/bin/chromium}"
for tool in node npm; do
  command -v "$tool" >/dev/null || { echo "skip: $tool not found"; exit 77; }
done
[ -x "$chromium" ] || { echo "skip: no Chromium at $chromium (apt-get install chromium)"; exit 77; }
mkdir -p "$work"
# One npm install per work folder; the two browser tests share one, so they take a lock.
exec 9>"$work/.npm.lock"
flock 9
if ! cmp -s "$here/package-lock.json" "$work/package-lock.json" || [ ! -d "$work/node_modules/playwright-core" ]; then
  cp "$here/package.json" "$here/package-lock.json" "$work/"
  (cd "$work" && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error)
fi
flock -u 9
NODE_PATH="$work/node_modules" CHROMIUM="$chromium" exec node "$here/$script" "$exe" "$work" "$@"
