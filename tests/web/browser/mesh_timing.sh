#!/usr/bin/env bash
# Times GET /api/sessions/1/files/deviation.ply with and without ?faces= against a stand-in
# station (serve --test-stages on a temporary data folder; by hand, not run by CTest):
#   tests/web/browser/mesh_timing.sh build/bin/handstation deviation.ply [faces]
set -euo pipefail
exe="$1"; ply="$2"; faces="${3:-16000}"
data=$(mktemp -d /tmp/hs_curl_XXXX)
echo 'tina-password' | "$exe" account add --data "$data" --username tina --role technician >/dev/null
"$exe" serve --data "$data" --port 0 --test-stages >"$data/log" 2>&1 &
pid=$!
trap 'kill $pid; wait $pid 2>/dev/null; rm -rf "$data"' EXIT
for i in $(seq 50); do grep -q '127.0.0.1:' "$data/log" && break; sleep 0.2; done
url=$(grep -o 'http://127.0.0.1:[0-9]*' "$data/log" | head -1)
csrf=$(curl -s -c "$data/c" -H 'Content-Type: application/json' -d '{"username":"tina","password":"tina-password"}' "$url/api/login" | python3 -c 'import json,sys; print(json.load(sys.stdin)["csrf_token"])')
curl -s -b "$data/c" -H 'Content-Type: application/json' -H "X-CSRF-Token: $csrf" -d '{"pseudonym":"M-1"}' "$url/api/sessions" >/dev/null
for i in $(seq 100); do [ -f "$data/captures/session_1/export/report.html" ] && break; sleep 0.1; done
sleep 0.5
cp "$ply" "$data/captures/session_1/export/deviation.ply"
t() { curl -s -b "$data/c" -o /dev/null -w "$1: %{http_code} %{size_download} bytes %{time_total} s\n" "$url/api/sessions/1/files/deviation.ply$2"; }
t "full" ""
t "faces=$faces first (decimates)" "?faces=$faces"
t "faces=$faces cached" "?faces=$faces"
t "faces=$faces cached" "?faces=$faces"
t "full" ""
